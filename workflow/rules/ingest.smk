# Ingestion: dataset files -> canonical sequences (adapters), then the pipeline's input per sequence.
# One job per chunk of sequences (common.smk: CHUNKS; grip batch runs each sequence's command in one process).

for chunk in CHUNKS if ADAPTER not in ("synth", "canonical") else ():

    rule:
        name:
            rule_name("convert", chunk)
        output:
            manifest=chunk_manifest("convert", chunk),
        log:
            chunk=chunk_log("convert", chunk),
        benchmark:
            chunk_benchmark("convert", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=3000,
            runtime=runtime_of(chunk, 10),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, convert_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"


for chunk in CHUNKS:

    rule:
        name:
            rule_name("ingest", chunk)
        input:
            raw=raw_manifest(chunk),
            mesh=chunk_mesh(chunk),
        output:
            manifest=chunk_manifest("ingest", chunk),
        log:
            chunk=chunk_log("ingest", chunk),
        benchmark:
            chunk_benchmark("ingest", chunk)
        conda:
            CONDA_ENV
        threads: 1
        resources:
            mem_mb=3000,
            runtime=runtime_of(chunk, 10),
        params:
            grip_version=GRIP_VERSION,
            jobs=batch_jobs(chunk, ingest_job),
        shell:
            "grip batch --summary {output.manifest:q} {params.jobs:q} > {log.chunk:q} 2>&1"
