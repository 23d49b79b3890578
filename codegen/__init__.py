"""bipedsim's symbolic side: model specs -> sympy derivation -> CasADi -> C in generated/.

Never imported by the runtime (bipedsim/), which reads only generated/.
"""
