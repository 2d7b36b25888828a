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
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=3000,
        runtime=20,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
        hand_input=config["sensors"]["hand_input"],
        future=config["sensors"]["n_future"],
    shell:
        "grip sensors {input.sequence:q} --mesh {input.mesh:q} --out {output:q}"
        " --hand-input {params.hand_input:q} --future {params.future:q} {params.body:q} > {log:q} 2>&1"
