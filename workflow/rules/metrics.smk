# Metrics per sequence: errors against ground truth where it exists, penetration, contact, slip, smoothness, the object
# moving unheld; the input hands measured the same way beside them. One job per chunk (grip batch).

for chunk in CHUNKS:

    rule:
        name:
            rule_name("compute_metrics", chunk)
        input:
            sequences=chunk_manifest(HANDS_STAGE, chunk),
            input_hands=chunk_manifest("ingest", chunk),
            mesh=chunk_mesh(chunk),
        output:
            manifest=chunk_manifest("compute_metrics", chunk),
            summaries=seq_files("metrics", chunk, ".json"),
            arrays=seq_files("metrics", chunk, ".npz"),
        log:
            chunk=chunk_log("compute_metrics", chunk),
        benchmark:
            chunk_benchmark("compute_metrics", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=3000,
            runtime=runtime_of(chunk, 20),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, metrics_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"
