"""The Snakemake workflow's own code: the dataset's sequence table and the pipeline's input preparation
(``grip.workflow.dataset``), and their commands ``grip table`` / ``grip prepare`` (``grip.workflow.cli``)."""
