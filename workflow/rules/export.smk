# Export of the upgraded dataset (canonical HDF5 here; source formats next to, never over, the raw data).


rule export:
    input:
        sequence="results/{dataset}/hands/{sequence}.h5",
    output:
        "results/{dataset}/export/{sequence}.h5",
    log:
        "logs/export/{dataset}/{sequence}.log",
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
        format=config["export"]["format"],
    shell:
        "grip export {input.sequence:q} --format {params.format:q} --out {output:q} {params.body:q} > {log:q} 2>&1"
