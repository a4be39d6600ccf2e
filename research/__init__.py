"""Research probes of the questions the paper leaves open, run from a checkout
(`python -m research.NAME`, or their targets in research.mk). Not installed with blurnav."""

from blurnav.trainer.kernels import pin_kernels

pin_kernels()  # before numpy loads, as the `blurnav` command does (trainer/kernels.py)
