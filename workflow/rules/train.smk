# The `train` target: ANet, CNet and RNet trained on this dataset's sequences with ground-truth hands
# (synthetic, or ingested GRAB-like data), from the same per-sequence sensor shards inference reads
# (grip train reads results/<dataset>/sensors/ as one merged shard folder). Splits: each sequence's
# (synth, adapters) or train.split_file. Plus the ablation variants of CNet (train.variants).


rule train:
    input:
        trained("anet"),
        trained("cnet"),
        trained("rnet"),
        variant_outputs(),


rule train_cnet:
    input:
        sensors=training_sensors,
        config=training_config("cnet"),
    output:
        model=trained("cnet"),
        state=f"results/{DATASET}/train/cnet/train_state.safetensors",
        log_csv=f"results/{DATASET}/train/cnet/log.csv",
        curves=report(
            f"results/{DATASET}/train/cnet/curves.png",
            caption="../report/training.rst",
            category="Training",
        ),
    log:
        f"logs/train_cnet/{DATASET}.log",
    benchmark:
        f"benchmarks/train_cnet/{DATASET}.tsv"
    conda:
        CONDA_ENV
    threads: 2
    resources:
        mem_mb=12000,
        runtime=240,
    params:
        grip_version=GRIP_VERSION,
        options=training_options,
        shards=SENSORS_FOLDER,
        out=subpath(output.model, parent=True),
    shell:
        "grip train cnet --shards {params.shards:q} --out {params.out:q}"
        " --config {input.config:q} {params.options:q} > {log:q} 2>&1"


# A CNet ablation (train.variants): train_cnet with the variant's config, into train/variants/<variant>/.
use rule train_cnet as train_variant with:
    input:
        sensors=training_sensors,
        config=lambda wildcards: resolve_path(config["train"]["variants"][wildcards.variant]),
    output:
        model=f"results/{DATASET}/train/variants/{{variant}}/model.safetensors",
        state=f"results/{DATASET}/train/variants/{{variant}}/train_state.safetensors",
        log_csv=f"results/{DATASET}/train/variants/{{variant}}/log.csv",
        curves=f"results/{DATASET}/train/variants/{{variant}}/curves.png",
    log:
        f"logs/train_variant/{DATASET}/{{variant}}.log",
    benchmark:
        f"benchmarks/train_variant/{DATASET}/{{variant}}.tsv"


rule train_rnet:
    input:
        sensors=training_sensors,
        cnet=trained("cnet"),
        config=training_config("rnet"),
    output:
        model=trained("rnet"),
        state=f"results/{DATASET}/train/rnet/train_state.safetensors",
        log_csv=f"results/{DATASET}/train/rnet/log.csv",
        curves=report(
            f"results/{DATASET}/train/rnet/curves.png",
            caption="../report/training.rst",
            category="Training",
        ),
        inputs=directory(f"results/{DATASET}/train/rnet_inputs"),
    log:
        f"logs/train_rnet/{DATASET}.log",
    benchmark:
        f"benchmarks/train_rnet/{DATASET}.tsv"
    conda:
        CONDA_ENV
    threads: 2
    resources:
        mem_mb=12000,
        runtime=240,
    params:
        grip_version=GRIP_VERSION,
        options=training_options,
        shards=SENSORS_FOLDER,
        out=subpath(output.model, parent=True),
    shell:
        "grip train rnet --shards {params.shards:q} --cnet {input.cnet:q} --rnet-inputs {output.inputs:q}"
        " --out {params.out:q} --config {input.config:q} {params.options:q} > {log:q} 2>&1"


rule train_anet:
    input:
        sensors=training_sensors,
        config=training_config("anet"),
    output:
        model=trained("anet"),
        state=f"results/{DATASET}/train/anet/train_state.safetensors",
        log_csv=f"results/{DATASET}/train/anet/log.csv",
        curves=report(
            f"results/{DATASET}/train/anet/curves.png",
            caption="../report/training.rst",
            category="Training",
        ),
    log:
        f"logs/train_anet/{DATASET}.log",
    benchmark:
        f"benchmarks/train_anet/{DATASET}.tsv"
    conda:
        CONDA_ENV
    threads: 2
    resources:
        mem_mb=8000,
        runtime=120,
    params:
        grip_version=GRIP_VERSION,
        options=training_options,
        shards=SENSORS_FOLDER,
        out=subpath(output.model, parent=True),
    shell:
        "grip train anet --shards {params.shards:q} --out {params.out:q}"
        " --config {input.config:q} {params.options:q} > {log:q} 2>&1"
