# Rendered previews: side-by-side MP4 (input vs upgraded hands) and a contact sheet per sequence.


rule render_preview:
    input:
        sequence="results/{dataset}/input/{sequence}.h5",
        upgraded="results/{dataset}/hands/{sequence}.h5",
        mesh=mesh_of,
    output:
        mp4=report(
            "results/{dataset}/previews/{sequence}.mp4",
            caption="../report/preview.rst",
            category="Previews",
            subcategory="{sequence}",
        ),
        png=report(
            "results/{dataset}/previews/{sequence}.png",
            caption="../report/contact_sheet.rst",
            category="Previews",
            subcategory="{sequence}",
        ),
    log:
        "logs/render_preview/{dataset}/{sequence}.log",
    benchmark:
        "benchmarks/render_preview/{dataset}/{sequence}.tsv"
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=3000,
        runtime=20,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
        width=config["preview"]["width"],
        height=config["preview"]["height"],
    shell:
        "grip render {input.sequence:q} --upgraded {input.upgraded:q} --mesh {input.mesh:q} --mp4 {output.mp4:q}"
        " --png {output.png:q} --width {params.width:q} --height {params.height:q} {params.body:q} > {log:q} 2>&1"
