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
        options=" ".join(f"--option {k}={v}" for k, v in (config["source"].get("options") or {}).items()),
    shell:
        "grip ingest --adapter {params.adapter} --root {params.root} --only {wildcards.sequence:q}"
        " --out {params.outdir} {params.options} {params.body} > {log} 2>&1"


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
        "grip prepare {params.source} --out {output} --mesh {input.mesh} --input-hands {params.input_hands}"
        " {params.body} > {log} 2>&1"
