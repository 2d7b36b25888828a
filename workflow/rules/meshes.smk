# Object-mesh cleaning (pymeshlab): one job per object.


rule clean_mesh:
    input:
        raw=object_raw,
    output:
        mesh="results/{dataset}/meshes/{object}.ply",
        report=report(
            "results/{dataset}/meshes/{object}.json",
            caption="../report/clean_mesh.rst",
            category="Meshes",
        ),
    log:
        "logs/clean_mesh/{dataset}/{object}.log",
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        grip_version=GRIP_VERSION,
        source=object_raw_file,
        scale=mesh_setting("scale"),
        face_budget=mesh_setting("face_budget"),
    shell:
        "grip clean-mesh --from-sequence {params.source} --out {output.mesh} --report {output.report}"
        " --scale {params.scale} --face-budget {params.face_budget} > {log} 2>&1"
