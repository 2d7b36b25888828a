# Physics checks (pybullet): the paper's 5-step rule, the 35-step displacement and a 1 s hold on carried frames, and on
# supported frames with the support present; one job per chunk (grip batch): the object's collision shape loads once.

for chunk in CHUNKS:

    rule:
        name:
            rule_name("check_physics", chunk)
        input:
            sequences=chunk_manifest(HANDS_STAGE, chunk),
            input_hands=chunk_manifest("ingest", chunk),
            mesh=chunk_mesh(chunk),
        output:
            manifest=chunk_manifest("check_physics", chunk),
            summaries=seq_files("physics", chunk, ".json"),
            frames=seq_files("physics", chunk, ".npz"),
        log:
            chunk=chunk_log("check_physics", chunk),
        benchmark:
            chunk_benchmark("check_physics", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=3000,
            runtime=runtime_of(chunk, 30),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, physics_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"
