# The hands: ANet on noisy arms (optional), CNet from the stage-1 sensors, then the proximity
# recomputed on CNet's hands and RNet. The weights are inputs: replacing a file reruns what follows.


rule denoise_arms:
    input:
        sequence="results/{dataset}/input/{sequence}.h5",
        mesh=mesh_of,
        anet=WEIGHTS["anet"],
    output:
        "results/{dataset}/arms/{sequence}.h5",
    log:
        "logs/denoise_arms/{dataset}/{sequence}.log",
    benchmark:
        "benchmarks/denoise_arms/{dataset}/{sequence}.tsv"
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=3000,
        runtime=20,
    params:
        grip_version=GRIP_VERSION,
    shell:
        "grip predict-stage anet {input.sequence:q} --mesh {input.mesh:q} --anet {input.anet:q} --out {output:q}"
        " > {log:q} 2>&1"


rule predict_hands:
    input:
        sequence=hands_input,
        sensors="results/{dataset}/sensors/{sequence}",
        cnet=WEIGHTS["cnet"],
    output:
        "results/{dataset}/cnet/{sequence}.h5",
    log:
        "logs/predict_hands/{dataset}/{sequence}.log",
    benchmark:
        "benchmarks/predict_hands/{dataset}/{sequence}.tsv"
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
    params:
        grip_version=GRIP_VERSION,
    shell:
        "grip predict-stage cnet {input.sequence:q} --shards {input.sensors:q} --cnet {input.cnet:q} --out {output:q}"
        " > {log:q} 2>&1"


rule refine_hands:
    input:
        sequence="results/{dataset}/cnet/{sequence}.h5",
        mesh=mesh_of,
        rnet=WEIGHTS["rnet"],
    output:
        "results/{dataset}/hands/{sequence}.h5",
    log:
        "logs/refine_hands/{dataset}/{sequence}.log",
    benchmark:
        "benchmarks/refine_hands/{dataset}/{sequence}.tsv"
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
    params:
        grip_version=GRIP_VERSION,
    shell:
        "grip predict-stage rnet {input.sequence:q} --mesh {input.mesh:q} --rnet {input.rnet:q} --out {output:q}"
        " > {log:q} 2>&1"
