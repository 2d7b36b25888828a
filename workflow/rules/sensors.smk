# Hand-sensor precomputation into HDF5 shards, one shard folder per sequence.


rule sensors:
    input:
        sequence=hands_input,
        mesh=mesh_of,
    output:
        directory("results/{dataset}/sensors/{sequence}"),
    log:
        "logs/sensors/{dataset}/{sequence}.log",
    benchmark:
        "benchmarks/sensors/{dataset}/{sequence}.tsv"
    params:
        grip_version=GRIP_VERSION,
        hand_input=config["sensors"]["hand_input"],
        future=config["sensors"]["n_future"],
    threads: 1
    resources:
        mem_mb=3000,
        runtime=20,
    conda:
        CONDA_ENV
    shell:
        "grip sensors {input.sequence} --mesh {input.mesh} --out {output}"
        " --hand-input {params.hand_input} --future {params.future} > {log} 2>&1"
