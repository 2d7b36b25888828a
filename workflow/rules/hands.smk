# The hands: ANet on noisy arms (optional), CNet from the stage-1 sensors, then the proximity recomputed on CNet's
# hands and RNet; one job per chunk (grip batch). The weights are inputs: replacing a file reruns what follows.

for chunk in CHUNKS if config["arms"]["denoise"] else ():

    rule:
        name:
            rule_name("denoise_arms", chunk)
        input:
            sequences=body_manifest(chunk),
            mesh=chunk_mesh(chunk),
            anet=WEIGHTS["anet"],
        output:
            manifest=chunk_manifest("denoise_arms", chunk),
        log:
            chunk=chunk_log("denoise_arms", chunk),
        benchmark:
            chunk_benchmark("denoise_arms", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=3000,
            runtime=runtime_of(chunk, 20),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, anet_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"


for chunk in CHUNKS:

    rule:
        name:
            rule_name("predict_hands", chunk)
        input:
            sequences=hands_manifest(chunk),
            sensors=chunk_manifest("sensors", chunk),
            cnet=WEIGHTS["cnet"],
        output:
            manifest=chunk_manifest("predict_hands", chunk),
        log:
            chunk=chunk_log("predict_hands", chunk),
        benchmark:
            chunk_benchmark("predict_hands", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=4000,
            runtime=runtime_of(chunk, 20),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, cnet_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"

    rule:
        name:
            rule_name("refine_hands", chunk)
        input:
            sequences=chunk_manifest("predict_hands", chunk),
            mesh=chunk_mesh(chunk),
            rnet=WEIGHTS["rnet"],
        output:
            manifest=chunk_manifest("refine_hands", chunk),
            sequences=seq_files(REFINED, chunk, ".h5"),
        log:
            chunk=chunk_log("refine_hands", chunk),
        benchmark:
            chunk_benchmark("refine_hands", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=4000,
            runtime=runtime_of(chunk, 20),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, rnet_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"
