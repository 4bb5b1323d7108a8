"""Every rule's script: hand the rule's inputs, outputs and log to its depi step."""

from depi.pipeline import from_snakemake

from_snakemake(snakemake)  # noqa: F821  (injected by Snakemake)
