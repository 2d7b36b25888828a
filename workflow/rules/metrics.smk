# Metrics per sequence: errors against ground truth where it exists, penetration, contact, slip, smoothness, the object
# moving unheld; the input hands measured the same way beside them.


rule compute_metrics:
    input:
        sequence="results/{dataset}/hands/{sequence}.h5",
        input_hands="results/{dataset}/input/{sequence}.h5",
        mesh=mesh_of,
    output:
        summary="results/{dataset}/metrics/{sequence}.json",
        arrays="results/{dataset}/metrics/{sequence}.npz",
    log:
        "logs/compute_metrics/{dataset}/{sequence}.log",
    benchmark:
        "benchmarks/compute_metrics/{dataset}/{sequence}.tsv"
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=3000,
        runtime=20,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
    shell:
        "grip metrics {input.sequence:q} --mesh {input.mesh:q} --out {output.summary:q} --npz {output.arrays:q}"
        " --input-hands {input.input_hands:q} {params.body:q} > {log:q} 2>&1"
