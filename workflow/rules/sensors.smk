# Hand-sensor precomputation into HDF5 shards, one shard folder per sequence; one job per chunk (grip batch).

for chunk in CHUNKS:

    rule:
        name:
            rule_name("sensors", chunk)
        input:
            sequences=[hands_file(s) for s in chunk.members],
            mesh=chunk_mesh(chunk),
        output:
            [directory(path) for path in seq_files("sensors", chunk)],
        log:
            chunk=chunk_log("sensors", chunk),
            sequences=seq_logs("sensors", chunk),
        benchmark:
            chunk_benchmark("sensors", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=3000,
            runtime=runtime_of(chunk, 20),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, sensors_job),
        shell:
            "grip batch {params.jobs:q} > {log.chunk:q} 2>&1"
