# Rendered previews: side-by-side MP4 (input vs upgraded hands) and a contact sheet per sequence.


rule render_preview:
    input:
        sequence="results/{dataset}/demo/sequence.h5",
        mesh="results/{dataset}/meshes/box.ply",
    output:
        mp4=report(
            "results/{dataset}/previews/{sequence}.mp4",
            caption="../report/preview.rst",
            category="Previews",
        ),
        png=report(
            "results/{dataset}/previews/{sequence}.png",
            caption="../report/contact_sheet.rst",
            category="Previews",
        ),
    log:
        "logs/render_preview/{dataset}/{sequence}.log",
    benchmark:
        "benchmarks/render_preview/{dataset}/{sequence}.tsv"
    params:
        grip_version=GRIP_VERSION,
    threads: 1
    resources:
        mem_mb=3000,
        runtime=20,
    conda:
        CONDA_ENV
    shell:
        "grip render {input.sequence} --mesh {input.mesh} --mp4 {output.mp4} --png {output.png} > {log} 2>&1"
