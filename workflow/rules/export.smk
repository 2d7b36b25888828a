# Export of the upgraded dataset (canonical HDF5 here; source formats next to, never over, the raw data); one job
# per chunk (grip batch).

for chunk in CHUNKS:

    rule:
        name:
            rule_name("export", chunk)
        input:
            sequences=chunk_manifest(HANDS_STAGE, chunk),
        output:
            manifest=chunk_manifest("export", chunk),
            sequences=[
                directory(path) if EXPORT_IS_FOLDER else path for path in seq_files("export", chunk, EXPORT_SUFFIX)
            ],
        log:
            chunk=chunk_log("export", chunk),
        benchmark:
            chunk_benchmark("export", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=2000,
            runtime=runtime_of(chunk, 10),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, export_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"
