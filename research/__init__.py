"""Research probes of the questions the paper leaves open, run from a checkout
(`python -m research.NAME`, or their targets in research.mk). Not installed with blurnav."""
