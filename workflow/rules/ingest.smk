# Ingestion: dataset files -> canonical sequences (adapters), then the pipeline's input per sequence.


rule convert:
    output:
        "results/{dataset}/raw/{sequence}.h5",
    log:
        "logs/convert/{dataset}/{sequence}.log",
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
        adapter=ADAPTER,
        root=config["source"].get("root"),
        outdir=lambda wildcards: f"results/{wildcards.dataset}/raw",
        options=adapter_options(),
        frame=source_frame_options(),
    shell:
        "grip ingest --adapter {params.adapter:q} --root {params.root:q} --only {wildcards.sequence:q}"
        " --out {params.outdir:q} {params.options:q} {params.frame:q} {params.body:q} > {log:q} 2>&1"


rule ingest:
    input:
        raw=raw_sequence,
        mesh=mesh_of,
    output:
        "results/{dataset}/input/{sequence}.h5",
    log:
        "logs/ingest/{dataset}/{sequence}.log",
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
        source=raw_sequence_file,
        input_hands=config["input_hands"],
    shell:
        "grip prepare {params.source:q} --out {output:q} --mesh {input.mesh:q} --input-hands {params.input_hands:q}"
        " {params.body:q} > {log:q} 2>&1"
