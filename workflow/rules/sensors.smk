# Hand-sensor precomputation into HDF5 shards, one shard folder per sequence; one job per chunk (grip batch).

for chunk in CHUNKS:

    rule:
        name:
            rule_name("sensors", chunk)
        input:
            sequences=hands_manifest(chunk),
            mesh=chunk_mesh(chunk),
        output:
            manifest=chunk_manifest("sensors", chunk),
        log:
            chunk=chunk_log("sensors", chunk),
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
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"
