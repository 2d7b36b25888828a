# The `evaluate` target: the paper's tables on the test split (sequences with ground-truth hands):
# the input-hand and nearest-neighbour baselines, CNet, CNet+RNet, the ablation variants, physics
# readings, runtime per frame and the perturbation benchmark (grip evaluate).


rule evaluate:
    input:
        unpack(evaluate_inputs),
    output:
        md=f"results/{DATASET}/evaluate/tables.md",
        json=f"results/{DATASET}/evaluate/tables.json",
        methods=report(
            f"results/{DATASET}/evaluate/tables.png",
            caption="../report/tables.rst",
            category="Evaluation",
        ),
        perturbation=report(
            f"results/{DATASET}/evaluate/perturbation.png",
            caption="../report/tables.rst",
            category="Evaluation",
        ),
    log:
        f"logs/evaluate/{DATASET}.log",
    benchmark:
        f"benchmarks/evaluate/{DATASET}.tsv"
    conda:
        CONDA_ENV
    threads: 2
    resources:
        mem_mb=8000,
        runtime=240,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
        options=evaluate_options,
        sequences=lambda wildcards: [seq_file("input", s, ".h5") for s in test_sequences()],
        shards=SENSORS_FOLDER,
        mesh_dir=folder_above("meshes", "meshes"),
        out=subpath(output.md, parent=True),
        every=config["physics"]["every"],
        max_frames=config["physics"]["max_frames"],
        seed=config["seed"],
    shell:
        "grip evaluate --sequences {params.sequences:q} --mesh-dir {params.mesh_dir:q} --cnet {input.cnet:q}"
        " --rnet {input.rnet:q} --anet {input.anet:q} --train-shards {params.shards:q} --train-split train"
        " --out {params.out:q} --every {params.every:q} --max-frames {params.max_frames:q} --seed {params.seed:q}"
        " {params.options:q} {params.body:q} > {log:q} 2>&1"
