"""The model specs: one short file per paper, each defining MODEL."""

from . import braun7, olensek8

MODELS = {m.MODEL.name: m for m in (olensek8, braun7)}
