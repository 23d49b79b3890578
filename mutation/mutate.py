"""`make mutate`: mutation testing of the runtime's core with cosmic-ray (docs/mutation.md).

Each module in MODULES is mutated with the operators that make plausible bugs (OPERATORS
below) and every mutant runs only that module's test selection, stopping at the first
failure, within a time limit of TIMEOUT_FACTOR x the selection's clean run.  cosmic-ray
writes each mutant into the source file it mutates, so the work happens in scratch copies
of the checkout (one per parallel job, build/mutation/job<N>/tree), never in it: a run
can be interrupted, and tests can go on in the checkout meanwhile.

    python mutation/mutate.py                   # every module, two jobs in parallel
    python mutation/mutate.py --jobs 1 bipedsim/contact.py bipedsim/walking.py
    python mutation/mutate.py --report          # the table of the last run (build/mutation/*.json)

The result of each module is build/mutation/<module>.json (counts and the surviving
mutants' diffs); the summary table is printed and written to build/mutation/report.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "build" / "mutation"
BIN = Path(sys.executable).parent

# Each module and the tests that exercise it: unit tests first (fast kills), then the
# shortest runs that reach it.  Paths that do not exist (yet) are left out.
CORE = "tests/test_core_properties.py"
MODULES = {
    "bipedsim/analysis.py": [
        CORE, "tests/test_human_gait.py",
        "tests/test_olensek_walking.py::test_every_case_settles_into_a_limit_cycle",
        "tests/test_braun.py::test_nominal_mean_speed_within_five_percent_of_the_paper"],
    "bipedsim/walking.py": [
        CORE, "tests/test_reliability.py::test_integrator_limit_follows_the_request_and_is_reported",
        "tests/test_reliability.py::test_zero_steps_is_never_walking",
        "tests/test_olensek_walking.py::test_a_fall_is_a_result_that_keeps_the_trajectory",
        "tests/test_braun.py::test_steps_stop_the_run"],
    "bipedsim/contact.py": [
        CORE, "tests/test_olensek_walking.py::test_impact_map_is_the_m_orthogonal_projection",
        "tests/test_olensek_walking.py::test_take_off_map_keeps_double_support_velocities",
        "tests/test_braun.py::test_impacts_never_raise_kinetic_energy",
        "tests/test_reliability.py::test_singular_constraint_sets_and_overflow_raise",
        "tests/test_olensek_walking.py::test_impacts_in_a_walk"],
    "bipedsim/hybrid.py": [
        "tests/test_hybrid.py", "tests/test_reliability.py::test_engine_polls_for_an_interrupt",
        "tests/test_olensek_walking.py::test_c_inner_loop_agrees_with_the_python_engine",
        "tests/test_braun.py::test_c_inner_loop_agrees_with_the_python_engine"],
    "bipedsim/olensek/between_step.py": [
        CORE, "tests/test_olensek_walking.py::test_converges_from_other_forward_velocities"],
    "bipedsim/olensek/references.py": [
        CORE, "tests/test_olensek_walking.py::test_every_case_settles_into_a_limit_cycle",
        "tests/test_olensek_walking.py::test_contacts_hold_to_1e9",
        "tests/test_bench.py::test_stride_map_sensitivities_agree_with_finite_differences"],
    "bipedsim/braun/analysis.py": [
        CORE, "tests/test_braun_analysis.py", "tests/test_human_gait.py::test_braun7_clinical_angles_by_hand",
        "tests/test_human_gait.py::test_moment_signs_oppose_the_flexion_their_torque_drives",
        "tests/test_braun.py::test_speed_readings_as_tabulated",
        "tests/test_braun.py::test_live_steps_equal_the_final_ones_and_partial_steps_are_left_out",
        "tests/test_braun.py::test_each_gait_walks_thirty_seconds_on_a_period_one_cycle"],
    "bipedsim/braun/system.py": [
        CORE, "tests/test_braun_contact_sets.py", "tests/test_braun.py::test_eq4_and_eq7_match_the_svd_pseudoinverse",
        "tests/test_braun.py::test_flat_foot_redundant_rows_give_the_motion_of_an_independent_subset",
        "tests/test_braun.py::test_torque_map_reproduces_the_desired_motion_when_fully_actuated",
        "tests/test_braun.py::test_torque_map_minimizes_the_weighted_acceleration_error_when_underactuated",
        "tests/test_braun.py::test_affine_maps_reproduce_the_eq7_motion",
        "tests/test_braun.py::test_feasible_torques_are_eq7_where_its_forces_push",
        "tests/test_braun.py::test_feasible_torques_never_pull_and_minimize_the_weighted_error",
        "tests/test_braun.py::test_active_rows_hold_to_1e9",
        "tests/test_braun.py::test_active_set_is_consistent",
        "tests/test_braun.py::test_physical_reading_has_no_consistent_set_at_the_nominal_start",
        "tests/test_braun.py::test_impacts_never_raise_kinetic_energy",
        "tests/test_braun.py::test_initial_state_correction_is_small_and_consistent",
        "tests/test_braun.py::test_guards_are_gaps_when_inactive_and_forces_when_active",
        "tests/test_braun.py::test_hip_spring_in_the_upper_body_frame_acts_on_the_hip_joint_angle",
        "tests/test_braun.py::test_model_error_controller_computes_with_its_model_plant_moves_with_its_own",
        "tests/test_braun.py::test_feasible_c_step_solves_the_same_qp_as_numpy",
        "tests/test_braun.py::test_nominal_walks_ten_seconds_and_reports_its_reading"],
    "bipedsim/bench/jacobians.py": ["tests/test_bench_rows.py", CORE, "tests/test_bench.py"],
    "bipedsim/settings.py": [
        CORE, "tests/test_paper_tables.py", "tests/test_reliability.py::test_meaningless_settings_are_refused",
        "tests/test_reliability.py::test_booleans_are_not_numbers",
        "tests/test_reliability.py::test_repeated_set_and_settings_that_do_nothing_warn",
        "tests/test_olensek_walking.py::test_cli_bad_settings", "tests/test_braun.py::test_bad_input_names_the_value",
        "tests/test_braun.py::test_at_changes_are_checked_before_the_run"],
}

# Operators that make plausible bugs: a sign or a product turned around, a bound moved by
# one or made strict, a condition negated, a number changed, a loop skipped.  Left out:
# bit operators, shifts, modulo and floor division in place of float arithmetic, and the
# variable replacer/inserter (a name swapped for an unrelated one), which multiply the
# mutants without standing for bugs anyone writes.
KEEP_BINARY = "Add_Sub|Sub_Add|Add_Mul|Sub_Mul|Mul_Div|Div_Mul|Mul_Add|Div_Sub|Pow_Mul"
KEEP_COMPARE = "Lt_LtE|LtE_Lt|Gt_GtE|GtE_Gt|Lt_GtE|Gt_LtE|LtE_Gt|GtE_Lt|Eq_NotEq|NotEq_Eq|Is_IsNot|IsNot_Is|In_NotIn|NotIn_In"
EXCLUDE = [f"core/ReplaceBinaryOperator_(?!({KEEP_BINARY})$)", f"core/ReplaceComparisonOperator_(?!({KEEP_COMPARE})$)",
           "core/ReplaceUnaryOperator_(?!(USub_UAdd|Delete_Not|Delete_USub)$)", "core/Variable", "core/RemoveDecorator"]
TIMEOUT_FACTOR, TIMEOUT_MIN = 3.0, 15.0
PYTEST = ["-x", "-q", "-p", "no:cacheprovider", "--no-header", "-W", "ignore"]


def scratch_tree(job: int) -> Path:
    """A copy of the checkout's tracked files (and its compiled libraries) for job `job`."""
    tree = OUT / f"job{job}" / "tree"
    if tree.exists():
        shutil.rmtree(tree)
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, check=True,
                           capture_output=True, text=True).stdout.split()
    for f in files:
        if (ROOT / f).is_file():
            (tree / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, tree / f)
    if (ROOT / "build" / "lib").is_dir():
        shutil.copytree(ROOT / "build" / "lib", tree / "build" / "lib")
    return tree


def selection(module: str, tree: Path) -> list[str]:
    return [t for t in MODULES[module] if (tree / t.split("::")[0]).exists()]


def module_name(module: str) -> str:
    return module.removeprefix("bipedsim/").removesuffix(".py").replace("/", ".")


def sample_out(db: Path, cap: int | None) -> int:
    """Leave at most `cap` mutants pending, evenly spaced over the module (by line, then
    operator); mark the others skipped.  Returns how many were sampled out."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    with use_db(str(db), WorkDB.Mode.open) as work_db:
        items = sorted(work_db.pending_work_items,
                       key=lambda w: (tuple(w.mutations[0].start_pos), w.mutations[0].operator_name,
                                      w.mutations[0].occurrence))
        if cap is None or len(items) <= cap:
            return 0
        keep = {round(i * (len(items) - 1) / (cap - 1)) for i in range(cap)}
        out = [w.job_id for k, w in enumerate(items) if k not in keep]
        work_db.set_multiple_results(out, WorkResult(output="sampled out", worker_outcome=WorkerOutcome.SKIPPED))
        return len(out)


def retest(db: Path, job_ids: list[str]) -> None:
    """Make the mutants `job_ids` pending again (their results deleted)."""
    import sqlite3

    with sqlite3.connect(db) as con:
        con.executemany("DELETE FROM work_results WHERE job_id = ?", [(j,) for j in job_ids])


def run_module(module: str, tree: Path, log, cap: int | None = None, again: bool = False) -> dict:
    """Mutate `module` in `tree` (again: re-test only the survivors of the last run, with the
    tests as they are now) and write build/mutation/<module>.json."""
    name = module_name(module)
    env = os.environ | {"PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": "1"}
    tests = selection(module, tree)
    command = [str(BIN / "python"), "-m", "pytest", *PYTEST, *tests]
    t0 = time.monotonic()
    clean = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True)
    clean_time = time.monotonic() - t0
    if clean.returncode != 0:
        raise RuntimeError(f"{module}: its tests fail before any mutation:\n{clean.stdout[-3000:]}")
    timeout = max(TIMEOUT_MIN, TIMEOUT_FACTOR * clean_time)
    config, db = tree / f"{name}.toml", tree / f"{name}.sqlite"
    config.write_text("\n".join([
        "[cosmic-ray]", f'module-path = "{module}"', f"timeout = {timeout:.1f}", "excluded-modules = []",
        f"test-command = {json.dumps(' '.join(command))}", "",
        "[cosmic-ray.distributor]", 'name = "local"', "",
        "[cosmic-ray.filters.operators-filter]", f"exclude-operators = {json.dumps(EXCLUDE)}", ""]))
    run = lambda *args: subprocess.run([str(BIN / args[0]), *args[1:]], cwd=tree, env=env, check=True,
                                       capture_output=True, text=True)
    before = None
    if again:
        before = json.loads((OUT / f"{name}.json").read_text())
        retest(db, [s["job_id"] for s in before["survivors"]])
        sampled = before["counts"].get("sampled_out", 0)
    else:
        db.unlink(missing_ok=True)
        run("cosmic-ray", "init", str(config), str(db))
        run("cr-filter-operators", str(db), str(config))
        sampled = sample_out(db, cap)
    log(f"{module}: clean run {clean_time:.1f} s, time limit {timeout:.0f} s per mutant"
        + (f", {len(before['survivors'])} survivors re-tested" if again else ""))
    t0 = time.monotonic()
    run("cosmic-ray", "exec", str(config), str(db))
    wall = time.monotonic() - t0
    dump = run("cosmic-ray", "dump", str(db)).stdout
    counts = {"killed": 0, "survived": 0, "timeout": 0, "incompetent": 0, "skipped": 0, "sampled_out": sampled}
    survivors = []
    for line in dump.splitlines():
        item, result = json.loads(line)
        if result is None:
            continue
        outcome = result["worker_outcome"]
        if outcome == "skipped":
            counts["skipped"] += result.get("output") != "sampled out"  # (sampled out: counted above)
        elif outcome != "normal":  # abnormal/exception: the mutant does not even import
            counts["incompetent"] += 1
        elif result["test_outcome"] == "survived":
            counts["survived"] += 1
            m = item["mutations"][0]
            survivors.append({"job_id": item["job_id"], "operator": m["operator_name"],
                              "occurrence": m["occurrence"], "line": m["start_pos"][0],
                              "diff": result.get("diff", "")})
        elif result["test_outcome"] == "killed" and result.get("output") == "timeout":
            counts["timeout"] += 1
        else:
            counts[result["test_outcome"]] = counts.get(result["test_outcome"], 0) + 1
    tested = counts["killed"] + counts["survived"] + counts["timeout"]
    out = {"module": module, "tree": str(tree), "tests": tests, "clean_time": clean_time, "timeout": timeout, "wall_time": wall,
           "counts": counts, "tested": tested, "survival": counts["survived"] / tested if tested else 0.0,
           "survivors": sorted(survivors, key=lambda s: s["line"])}
    if before is not None:  # the wall time of the first run and the re-test
        out["wall_time_first"] = before.get("wall_time_first", before["wall_time"])
        out["survived_before"] = before.get("survived_before", before["counts"]["survived"])
    (OUT / f"{name}.json").write_text(json.dumps(out, indent=1))
    log(f"{module}: {tested} mutants, {counts['survived']} survived ({100 * out['survival']:.0f} %), "
        f"{wall:.0f} s")
    return out


def report() -> str:
    rows = [json.loads(p.read_text()) for p in sorted(OUT.glob("*.json"))]
    lines = ["| module | mutants | killed | timeout | survived | survival | clean run, s | wall, s |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c = r["counts"]
        lines.append(f"| `{r['module']}` | {r['tested']} | {c['killed']} | {c['timeout']} | {c['survived']} "
                     f"| {100 * r['survival']:.1f} % | {r['clean_time']:.1f} | {r['wall_time']:.0f} |")
    total = sum(r["tested"] for r in rows)
    surv = sum(r["counts"]["survived"] for r in rows)
    lines.append(f"| all | {total} | | | {surv} | {100 * surv / max(total, 1):.1f} % | | "
                 f"{sum(r['wall_time'] for r in rows):.0f} |")
    for r in rows:
        for s in r["survivors"]:
            lines.append(f"\n`{r['module']}:{s['line']}` {s['operator']}\n```diff\n{s['diff'].strip()}\n```")
    text = "\n".join(lines) + "\n"
    (OUT / "report.md").write_text(text)
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="*", help=f"modules to mutate (default: all {len(MODULES)})")
    ap.add_argument("--jobs", type=int, default=2, help="modules mutated in parallel (default 2)")
    ap.add_argument("--cap", type=int, default=None,
                    help="at most this many mutants per module, evenly spaced (default: all)")
    ap.add_argument("--again", action="store_true",
                    help="re-test only the last run's survivors, with the checkout's tests as they are now")
    ap.add_argument("--report", action="store_true", help="only print the table of the last run")
    args = ap.parse_args(argv)
    if args.report:
        print(report(), end="")
        return 0
    modules = args.modules or list(MODULES)
    unknown = [m for m in modules if m not in MODULES]
    if unknown:
        ap.error(f"not configured: {unknown}; configured: {list(MODULES)}")
    if args.again:  # the last run's mutants are of the module as it was then
        for m in modules:
            last = OUT / f"{module_name(m)}.json"
            if not last.exists():
                ap.error(f"--again: {m} has no last run ({last}); run it without --again first")
            tree = Path(json.loads(last.read_text())["tree"])
            if not (tree / m).exists() or (tree / m).read_bytes() != (ROOT / m).read_bytes():
                ap.error(f"--again: {m} changed since its last run (or its tree {tree} is gone): its survivors "
                         f"are mutants of the old file; run it without --again")
    OUT.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    log = lambda msg: print(f"[{time.monotonic() - t0:6.0f} s] {msg}", flush=True)
    # the slowest modules first, dealt out in turn, so that the jobs end at about the same time
    queues = [modules[j::args.jobs] for j in range(args.jobs)]

    def job(j):
        if not args.again:
            tree = scratch_tree(j)
            return [run_module(m, tree, log, args.cap) for m in queues[j]]
        out = []
        for m in queues[j]:  # the module's own tree and session, with the tests as they are now
            tree = Path(json.loads((OUT / f"{module_name(m)}.json").read_text())["tree"])
            shutil.rmtree(tree / "tests")
            shutil.copytree(ROOT / "tests", tree / "tests", ignore=shutil.ignore_patterns("__pycache__"))
            out.append(run_module(m, tree, log, again=True))
        return out

    with ThreadPoolExecutor(args.jobs) as pool:
        list(pool.map(job, range(args.jobs)))
    log(f"done in {time.monotonic() - t0:.0f} s with {args.jobs} job(s)")
    print(report(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
