# Retargeting (common.smk: RETARGET): Anny fitted to each prepared sequence before the sensors, and the fingers
# generated on Anny mapped back onto the dataset's body after RNet, with a report per sequence; one job per chunk.

for chunk in CHUNKS if RETARGET else ():

    rule:
        name:
            rule_name("retarget_body", chunk)
        input:
            sequences=chunk_manifest("ingest", chunk),
        output:
            manifest=chunk_manifest("retarget_body", chunk),
        log:
            chunk=chunk_log("retarget_body", chunk),
        benchmark:
            chunk_benchmark("retarget_body", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=3000,
            runtime=runtime_of(chunk, 20),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, retarget_body_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"

    rule:
        name:
            rule_name("retarget_hands", chunk)
        input:
            sequences=chunk_manifest("refine_hands", chunk),
            mesh=chunk_mesh(chunk),
        output:
            manifest=chunk_manifest("retarget_hands", chunk),
            sequences=seq_files("hands", chunk, ".h5"),
            reports=seq_files("retarget", chunk, ".json"),
        log:
            chunk=chunk_log("retarget_hands", chunk),
        benchmark:
            chunk_benchmark("retarget_hands", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=3000,
            runtime=runtime_of(chunk, 20),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, retarget_hands_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"
