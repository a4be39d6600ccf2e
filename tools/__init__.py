"""Developer tools, run from a checkout (`python -m tools.NAME`): the firmware build and
on-target tests, the bench, C-Python parity, replay recording, the README tables, the results
manifest. Not installed with blurnav."""

from blurnav.trainer.kernels import pin_kernels

pin_kernels()  # before numpy loads, as the `blurnav` command does (trainer/kernels.py)
