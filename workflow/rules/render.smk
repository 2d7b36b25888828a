# Rendered previews: side-by-side MP4 (input vs upgraded hands) and a contact sheet per previewed sequence (config
# preview.sample, preview.sequences); one job per chunk, for its previewed sequences.

for chunk in (preview_chunk(c) for c in CHUNKS if any(previewed(s) for s in c.members)):

    rule:
        name:
            rule_name("render_preview", chunk)
        input:
            sequences=chunk_manifest("ingest", chunk),
            upgraded=chunk_manifest(HANDS_STAGE, chunk),
            mesh=chunk_mesh(chunk),
        output:
            manifest=chunk_manifest("render_preview", chunk),
            mp4=[
                reported(path, caption="../report/preview.rst", category="Previews", subcategory=sequence)
                for sequence, path in zip(chunk.members, seq_files("previews", chunk, ".mp4"))
            ],
            png=[
                reported(path, caption="../report/contact_sheet.rst", category="Previews", subcategory=sequence)
                for sequence, path in zip(chunk.members, seq_files("previews", chunk, ".png"))
            ],
        log:
            chunk=chunk_log("render_preview", chunk),
        benchmark:
            chunk_benchmark("render_preview", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=3000,
            runtime=runtime_of(chunk, 20),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, render_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"
