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
        max_faces=config["meshes"]["max_faces"],
        max_bytes=config["meshes"]["max_bytes"],
        # a mesh still open after repair passes (marked open) instead of failing
        allow_open=lambda wildcards: ["--allow-open"] if mesh_setting("allow_open")(wildcards) else [],
        units=config["source"].get("units", "m") if ADAPTER not in ("synth", "canonical") else "m",
        # a canonical file names its mesh itself: it must lie in the dataset's folders (adapters check at convert)
        roots=canonical_mesh_roots(),
    shell:
        "grip clean-mesh --from-sequence {params.source:q} --out {output.mesh:q} --report {output.report:q}"
        " --scale {params.scale:q} --face-budget {params.face_budget:q} --units {params.units:q}"
        " --max-faces {params.max_faces:q} --max-bytes {params.max_bytes:q}"
        " {params.allow_open:q} {params.roots:q} > {log:q} 2>&1"
