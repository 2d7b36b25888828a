# Hand-sensor precomputation into HDF5 shards.


rule sensors:
    input:
        sequence="results/{dataset}/demo/sequence.h5",
        mesh="results/{dataset}/meshes/box.ply",
    output:
        shards=directory("results/{dataset}/sensors"),
    log:
        "logs/sensors/{dataset}.log",
    benchmark:
        "benchmarks/sensors/{dataset}.tsv"
    params:
        grip_version=GRIP_VERSION,
        hand_input=lambda wildcards: config["sensors"]["hand_input"],
        future=lambda wildcards: config["sensors"]["n_future"],
    threads: 2
    resources:
        mem_mb=4000,
        runtime=30,
    conda:
        CONDA_ENV
    shell:
        "grip sensors {input.sequence} --mesh {input.mesh} --out {output.shards}"
        " --hand-input {params.hand_input} --future {params.future} > {log} 2>&1"
