# The `transfer` target (grasp transfer, the paper's supplementary application): for each pair of
# transfer.pairs, a sequence's body motion with another object of this dataset (scaled to the same
# size, placed where the old one was), its hands generated and scored without ground truth.


rule transfer:
    input:
        transfer_outputs,


rule transfer_grasp:
    input:
        sequence=lambda wildcards: manifests_of("ingest", [wildcards.sequence]),
        mesh=mesh_of,
        target="results/{dataset}/meshes/{object}.ply",
        cnet=WEIGHTS["cnet"],
        rnet=WEIGHTS["rnet"],
    output:
        sequence="results/{dataset}/transfer/{sequence}/{object}.h5",
        mesh="results/{dataset}/transfer/{sequence}/{object}.ply",
        summary="results/{dataset}/transfer/{sequence}/{object}.json",
    log:
        "logs/transfer_grasp/{dataset}/{sequence}/{object}.log",
    benchmark:
        "benchmarks/transfer_grasp/{dataset}/{sequence}/{object}.tsv"
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
        sequence=lambda wildcards: seq_file("input", wildcards.sequence, ".h5"),
        every=config["physics"]["every"],
        max_frames=config["physics"]["max_frames"],
    shell:
        "grip transfer {params.sequence:q} --mesh {input.mesh:q} --object {input.target:q}"
        " --object-id {wildcards.object:q} --out {output.sequence:q} --out-mesh {output.mesh:q}"
        " --summary {output.summary:q} --cnet {input.cnet:q} --rnet {input.rnet:q} --every {params.every:q}"
        " --max-frames {params.max_frames:q} {params.body:q} > {log:q} 2>&1"
