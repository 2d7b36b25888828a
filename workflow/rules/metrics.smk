# Metrics per sequence: errors against ground truth where it exists, penetration, contact, slip, smoothness, the object
# moving unheld; the input hands measured the same way beside them. One job per chunk (grip batch).

for chunk in CHUNKS:

    rule:
        name:
            rule_name("compute_metrics", chunk)
        input:
            sequences=seq_files("hands", chunk, ".h5"),
            input_hands=seq_files("input", chunk, ".h5"),
            mesh=chunk_mesh(chunk),
        output:
            summaries=seq_files("metrics", chunk, ".json"),
            arrays=seq_files("metrics", chunk, ".npz"),
        log:
            chunk=chunk_log("compute_metrics", chunk),
            sequences=seq_logs("compute_metrics", chunk),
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
            "grip batch {params.jobs:q} > {log.chunk:q} 2>&1"
