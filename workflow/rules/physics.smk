# Physics checks (pybullet): the paper's 5-step rule, the 35-step displacement and a 1 s hold on carried frames, and on
# supported frames with the support present.


rule check_physics:
    input:
        sequence="results/{dataset}/hands/{sequence}.h5",
        input_hands="results/{dataset}/input/{sequence}.h5",
        mesh=mesh_of,
    output:
        summary="results/{dataset}/physics/{sequence}.json",
        frames="results/{dataset}/physics/{sequence}.npz",
    log:
        "logs/check_physics/{dataset}/{sequence}.log",
    benchmark:
        "benchmarks/check_physics/{dataset}/{sequence}.tsv"
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=3000,
        runtime=30,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
        every=config["physics"]["every"],
        max_frames=config["physics"]["max_frames"],
        max_supported=config["physics"]["max_supported"],
        protocol=config["physics"]["protocol"],
    shell:
        "grip check-physics {input.sequence:q} --mesh {input.mesh:q} --out {output.summary:q}"
        " --frames-npz {output.frames:q} --every {params.every:q} --max-frames {params.max_frames:q}"
        " --max-supported {params.max_supported:q} --protocol {params.protocol:q}"
        " --input-hands {input.input_hands:q} {params.body:q}"
        " > {log:q} 2>&1"
