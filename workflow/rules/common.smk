# Shared workflow pieces: config validation, the sequence table, wildcard constraints, input functions.
import grip
from functools import lru_cache
from grip.files import is_failure_marker
from grip.workflow.batch import BatchJob
from grip.workflow.chunks import plan_chunks
from grip.workflow.dataset import retargets
from grip.workflow.dataset import sequence_table
from grip.workflow.dataset import weight_paths
from snakemake.utils import validate

validate(config, "../schemas/config.schema.yaml")


def resolve_path(path):
    """A config path: as given if it exists (or is absolute), else relative to the workflow's folder."""
    from pathlib import Path

    if path is None or Path(path).is_absolute() or Path(path).exists():
        return path
    return str(Path(workflow.basedir) / path)


config["source"]["config"] = resolve_path(config["source"].get("config"))
config["source"]["root"] = resolve_path(config["source"].get("root"))
GRIP_VERSION = grip.__version__
DATASET = config["dataset"]
ADAPTER = config["source"]["adapter"]
SYNTH_DIR = f"results/{DATASET}/synth"
CONDA_ENV = "../../envs/grip.yaml"
# The parse-time table; for synth, its plan: what runs is table() (input functions only).
PLANNED = sequence_table(config)
WEIGHTS = weight_paths(config["weights"])
# The body-model options of every command that loads a body (params.body): the SMPL-X model folder when one is
# set. A sequence file names its own body model and gender; grip train is also told them (training_options).
# Options are lists, written into shell lines with {params.x:q}: each word quoted (no config value is shell code).
BODY = config["body_model"]
BODY_OPTIONS = ["--smplx-dir", BODY["smplx_dir"]] if BODY.get("smplx_dir") else []
# Retargeting (body_model.retarget): the weights are for another body model than the dataset's (the shipped Anny
# weights on SMPL-X data). Then retarget_body fits Anny to each prepared sequence (results/<ds>/anny/), ANet,
# the sensors and the networks run on it, RNet writes results/<ds>/generated/, and retarget_hands maps the fingers
# back onto the dataset's body: hands/ holds the dataset's model as without retargeting.
RETARGET = retargets(config, WEIGHTS["cnet"])
# export/<id><suffix> in the export format's own kind of file: a GRAB or generic .npz, an InterCap segment folder
# (res_1.pkl, res_2.pkl), a canonical .h5.
EXPORT_SUFFIX = {"grab": ".npz", "generic": ".npz", "intercap": "", "hdf5": ".h5"}[config["export"]["format"]]
EXPORT_IS_FOLDER = EXPORT_SUFFIX == ""
REFINED = "generated" if RETARGET else "hands"  # where RNet writes
HANDS_STAGE = "retarget_hands" if RETARGET else "refine_hands"  # whose manifest the stages after the hands read


def adapter_options():
    """``--option key=value`` of each ``source.options`` entry, for grip ingest: the value as YAML, which grip
    ingest reads back (``yaml.safe_load``) to the config's own value (a string stays a string, even "yes")."""
    import yaml

    options = []
    for key, value in (config["source"].get("options") or {}).items():
        text = yaml.safe_dump(value, default_flow_style=True, allow_unicode=True, width=float("inf"))
        text = text.removesuffix("\n...\n").removesuffix("\n")  # a plain scalar ends its document: "x\n...\n"
        options += ["--option", f"{key}={text}"]
    return options


def canonical_mesh_roots():
    """``--mesh-root`` of the canonical adapter's root and ``source.mesh_root`` (other sources: none)."""
    if ADAPTER != "canonical":
        return []
    folders = [config["source"]["root"], *(config["source"].get("mesh_root") or [])]
    return [word for folder in folders for word in ("--mesh-root", folder)]


def source_frame_options():
    """grip ingest's units, up axis and extra mesh folders (``source.units``, ``up_axis``, ``mesh_root``)."""
    source = config["source"]
    options = ["--units", source.get("units", "m"), "--up-axis", source.get("up_axis", "z")]
    for folder in source.get("mesh_root") or []:
        options += ["--mesh-root", folder]
    return options


wildcard_constraints:
    dataset=r"[A-Za-z0-9][A-Za-z0-9_.-]*",
    object=r"[A-Za-z0-9][A-Za-z0-9_.+-]*",
    sequence=r"[A-Za-z0-9][A-Za-z0-9_.+-]*(/[A-Za-z0-9][A-Za-z0-9_.+-]*)*",


def table():
    """sequence id -> TableEntry of the sequences the workflow runs, for input functions (and params): the
    parse-time table, or for synth the planned sequences synth really wrote (after its checkpoint).
    """
    if ADAPTER != "synth":
        return PLANNED
    return written_table(checkpoints.synth.get(dataset=DATASET).output[0])


def written_table(synth_dir):
    """The planned sequences found written in the synth folder (none before synth finished), in plan order."""
    from pathlib import Path

    card = Path(synth_dir) / "card.json"
    return _written_table(str(synth_dir), card.stat().st_mtime_ns if card.is_file() else None)


@lru_cache
def _written_table(synth_dir, card_mtime):
    from grip.workflow.dataset import written_synth_entries

    written = {e.sequence_id: e for e in written_synth_entries(synth_dir)}
    return {s: written[s] for s in PLANNED if s in written}


def objects():
    return sorted({entry.object_id for entry in table().values()})


def results(stage, pattern):
    """results/<dataset>/<stage>/<pattern> for every sequence (in input functions: sequences()); previews for
    the previewed ones."""
    return [f"results/{DATASET}/{stage}/{s}{pattern}" for s in sequences() if stage != "previews" or previewed(s)]


def preview_sample():
    """The sequences with previews: ``preview.sample`` per object (the first in table order) or all, and
    ``preview.sequences``."""
    sample, extra = config["preview"]["sample"], set(config["preview"]["sequences"])
    unknown = sorted(extra - set(PLANNED))
    if unknown:
        raise ValueError(f"preview.sequences: {unknown[0]!r} is not a sequence of dataset {DATASET!r}")
    chosen, per_object = set(extra), {}
    for sequence, entry in PLANNED.items():
        per_object[entry.object_id] = per_object.get(entry.object_id, 0) + 1
        if sample == "all" or per_object[entry.object_id] <= sample:
            chosen.add(sequence)
    return chosen


PREVIEWED = preview_sample()


def previewed(sequence):
    return sequence in PREVIEWED


def raw_input(sequence):
    """What reading a sequence's canonical file waits for: the synth folder (a checkpoint), a canonical file, or
    the manifest of its chunk's convert job."""
    if ADAPTER == "synth":
        return SYNTH_DIR
    if ADAPTER == "canonical":
        return PLANNED[sequence].source
    return chunk_manifest("convert", CHUNK_OF[sequence])


def raw_manifest(chunk):
    """What a chunk's ingest waits for: convert's manifest, the synth folder, or the canonical files."""
    if ADAPTER == "synth":
        return SYNTH_DIR
    if ADAPTER == "canonical":
        return sorted({PLANNED[s].source for s in chunk.members})
    return chunk_manifest("convert", chunk)


def raw_source(sequence):
    """The canonical file a sequence's ingest reads (for synth, its file in the synth folder)."""
    if ADAPTER == "synth":
        return table().get(sequence, PLANNED[sequence]).source
    if ADAPTER == "canonical":
        return PLANNED[sequence].source
    return seq_file("raw", sequence, ".h5")


def first_of_object(wildcards):
    """A sequence showing ``wildcards.object``: its raw file names the object's mesh."""
    found = [s for s, e in table().items() if e.object_id == wildcards.object]
    if not found:
        raise ValueError(f"object {wildcards.object!r}: no sequence of dataset {DATASET!r} shows it")
    return found[0]


def object_raw(wildcards):
    return raw_input(first_of_object(wildcards))


def object_raw_file(wildcards):
    return raw_source(first_of_object(wildcards))


def mesh_setting(name):
    """A cleaning parameter for one object: its override in meshes.objects, else the default."""
    return lambda wildcards: config["meshes"]["objects"].get(wildcards.object, {}).get(name, config["meshes"][name])


# -- chunks: each per-sequence stage runs one job per chunk (grip batch: one process, one log per sequence) -------
# A chunk holds about config["chunk"] sequences of one object (grip.workflow.chunks: stable under additions).
# A sequence whose command fails leaves failure markers (empty files) at its outputs and the others go on;
# the stages after it do not run it (grip.workflow.batch). Rules are made per chunk at parse time, from the
# planned table (for synth: its plan; a planned sequence synth did not write is marked failed at ingest).
CHUNKS = plan_chunks({s: e.object_id for s, e in PLANNED.items()}, config["chunk"])
CHUNK_OF = {sequence: chunk for chunk in CHUNKS for sequence in chunk.members}


def manifests_of(stage, sequences):
    """The manifests of ``stage`` for the chunks holding ``sequences``: what a target that reads those sequences'
    files of that stage waits for. The intermediate stages (convert, ingest, denoise_arms, sensors,
    predict_hands) declare only their manifests: ~100,000 per-sequence files less for Snakemake to plan over
    in a 10,000-sequence dataset. Their files are at results/<dataset>/<stage>/<sequence>...; a chunk whose
    intermediate file was deleted reruns with --forcerun <rule> (or when its manifest is deleted)."""
    return sorted({chunk_manifest(stage, CHUNK_OF[s]) for s in sequences})


def rule_name(stage, chunk):
    """A chunk's rule: ``<stage>_<object>_<k>``, the object id made a Python name (stable when objects change)."""
    import re
    import zlib

    tag = re.sub(r"[^A-Za-z0-9_]", "_", chunk.object_id)
    if tag != chunk.object_id:  # "a.b" and "a_b" stay apart
        tag += f"_{zlib.crc32(chunk.object_id.encode()):08x}"
    return f"{stage}_{tag}_{chunk.name.rsplit('.', 1)[1]}"


def seq_file(stage, sequence, suffix=""):
    """results/<dataset>/<stage>/<sequence><suffix>."""
    return f"results/{DATASET}/{stage}/{sequence}{suffix}"


def seq_files(stage, chunk, suffix=""):
    return [seq_file(stage, s, suffix) for s in chunk.members]


def seq_log(stage, sequence):
    """A sequence's own log of a stage, as before chunks: logs/<stage>/<dataset>/<sequence>.log."""
    return f"logs/{stage}/{DATASET}/{sequence}.log"


def chunk_log(stage, chunk):
    """The chunk job's own log: one line per sequence (ok / FAILED, seconds) and a JSON summary."""
    return f"logs/chunks/{stage}/{DATASET}/{chunk.name}.log"


def chunk_manifest(stage, chunk):
    """What a chunk job writes last (grip batch --summary: each sequence ok or failed): the stages after it take
    it as their input instead of the chunk's per-sequence files (a few files for Snakemake to look up per job,
    not one per sequence). A chunk job reruns when one of its outputs is missing."""
    return f"results/{DATASET}/chunks/{stage}/{chunk.name}.json"


def body_manifest(chunk):
    """The manifest of the body the networks run on: the retargeted one (retarget_body), else the input."""
    return chunk_manifest("retarget_body" if RETARGET else "ingest", chunk)


def hands_manifest(chunk):
    """The manifest of what the hand networks start from: the denoised arms if ANet runs, else the body."""
    return chunk_manifest("denoise_arms", chunk) if config["arms"]["denoise"] else body_manifest(chunk)


def chunk_benchmark(stage, chunk):
    return f"benchmarks/chunks/{stage}/{DATASET}/{chunk.name}.tsv"


def preview_chunk(chunk):
    """The chunk with its previewed sequences only (render_preview's jobs)."""
    import dataclasses

    return dataclasses.replace(chunk, members=tuple(s for s in chunk.members if previewed(s)))


def reported(path, **caption):
    """``report(path, ...)`` for ``snakemake --report``, but a missing file (a cancelled or unfinished chunk: its
    job is in the report's DAG for the chunk's finished sequences) or a failure marker (a sequence whose preview
    failed inside its chunk) as a plain output: the report packs the previews that exist, not empty files. Only
    ``--report`` reads the flag, and it parses the workflow after the run."""
    from pathlib import Path

    return report(path, **caption) if Path(path).is_file() and not is_failure_marker(path) else path


def chunk_mesh(chunk):
    """The cleaned mesh of a chunk's object."""
    return f"results/{DATASET}/meshes/{chunk.object_id}.ply"


def sequence_mesh(sequence):
    """The cleaned mesh of a sequence's object."""
    return f"results/{DATASET}/meshes/{PLANNED[sequence].object_id}.ply"


def mesh_of(wildcards):
    """An input function: the cleaned mesh of ``wildcards.sequence``'s object (a clear error for an unknown id)."""
    if wildcards.sequence not in PLANNED:
        raise ValueError(f"sequence {wildcards.sequence!r} is not in dataset {DATASET!r}")
    return sequence_mesh(wildcards.sequence)


def body_file(sequence):
    """The sequence the networks run on: its Anny fit when retargeting, else the prepared input."""
    return seq_file("anny" if RETARGET else "input", sequence, ".h5")


def hands_file(sequence):
    """What the hand networks start from: the denoised arms if ANet runs, else body_file."""
    return seq_file("arms", sequence, ".h5") if config["arms"]["denoise"] else body_file(sequence)


def batch_jobs(chunk, job):
    """A chunk rule's params: ``job(sequence)`` (a BatchJob) of each member, as one JSON word each."""
    return lambda wildcards: [job(s).to_json() for s in chunk.members]


def runtime_of(chunk, minutes):
    """A chunk job's runtime in minutes: ``minutes`` per sequence (resources.runtime, e.g. SLURM's --time)."""
    return minutes * len(chunk.members)


# What the default target asks of each sequence: results/<dataset>/<stage>/<id><suffix>.
SEQUENCE_OUTPUTS = (
    ("hands", ".h5"),
    ("physics", ".json"),
    ("metrics", ".json"),
    ("previews", ".mp4"),
    ("export", EXPORT_SUFFIX),
)


REPORT_HTML = f"results/{DATASET}/report/summary.html"
FAILURES_JSON = f"results/{DATASET}/report/failures.json"
VERIFIED_JSON = f"results/{DATASET}/report/upgraded.json"


# The stages whose chunk manifests stand for the default target's per-sequence outputs.
FINAL_STAGES = (HANDS_STAGE, "check_physics", "compute_metrics", "render_preview", "export")


def final_manifests():
    """The chunk manifests of FINAL_STAGES (render_preview: the chunks with a previewed sequence) of the chunks
    that run: for synth, those holding a sequence synth wrote (in an input function: after its checkpoint)."""
    written = table()
    return [
        chunk_manifest(stage, chunk)
        for stage in FINAL_STAGES
        for chunk in CHUNKS
        if any(s in written for s in chunk.members)
        and (stage != "render_preview" or any(previewed(s) for s in chunk.members))
    ]


def sequence_results(wildcards):
    """What failures and report wait for: every chunk's final manifests; in ``snakemake --report`` mode the
    files of the sequences that finished (a failed or cancelled chunk is not planned again there)."""
    if report_mode():
        return [*results("metrics", ".json"), *results("physics", ".json"), *results("previews", ".mp4")]
    return final_manifests()


def final_outputs(wildcards):
    """The default target's input function: every chunk's final manifests (each stands for its sequences'
    outputs), the report, and the check that no sequence failed (the verify rule); in ``--report`` mode the
    outputs of the sequences that finished, and the report."""
    if report_mode():
        return [*(path for stage, suffix in SEQUENCE_OUTPUTS for path in results(stage, suffix)), REPORT_HTML]
    return [*final_manifests(), REPORT_HTML, VERIFIED_JSON]


def report_mode():
    """True while Snakemake builds the DAG of ``snakemake --report`` (its ``create_report`` is on the call stack):
    the report then packs the sequences that finished, and its Summary names the others (reported_sequences)."""
    import sys

    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_name == "create_report" and str(frame.f_globals.get("__name__")).startswith("snakemake"):
            return True
        frame = frame.f_back
    return False


def sequences():
    """The sequence ids the default target asks for: table()'s; for ``--report``, only those that finished."""
    return reported_sequences()[0] if report_mode() else list(table())


@lru_cache
def reported_sequences():
    """(finished, unfinished) sequence ids, for ``--report`` (nothing runs: read once): finished sequences have
    every default-target output and every file the report shows of them; the planned others (failed, or not run
    yet) are unfinished."""
    from pathlib import Path

    entries = table()
    finished = [
        s
        for s, e in entries.items()
        if all(
            Path(p).exists() and not is_failure_marker(p)
            for p in (*sequence_outputs(s), f"results/{DATASET}/meshes/{e.object_id}.json")
        )
    ]
    return finished, [s for s in PLANNED if s not in finished]


def sequence_outputs(sequence):
    """A sequence's default-target outputs, and its contact sheet (a file the report shows) where previewed."""
    outputs = [f"results/{DATASET}/{stage}/{sequence}{suffix}" for stage, suffix in SEQUENCE_OUTPUTS]
    if not previewed(sequence):
        return [path for path in outputs if "/previews/" not in path]
    return [*outputs, f"results/{DATASET}/previews/{sequence}.png"]


def unfinished_sequences(wildcards):
    """For the caption of the report rule's summary in ``snakemake --report``: each unfinished sequence with the
    stage failures.json gives it; otherwise empty (so a run's params never depend on what exists)."""
    if not report_mode():
        return []
    import json
    from pathlib import Path

    try:
        recorded = json.loads(Path(FAILURES_JSON).read_text())
    except (OSError, ValueError):
        recorded = {}
    recorded = recorded if isinstance(recorded, dict) else {}

    def stage(sequence):
        entry = recorded.get(sequence)
        if not isinstance(entry, dict):
            return "not run"
        return "cancelled" if entry.get("cancelled") else f"failed at {entry.get('stage')}"

    return [f"{s} ({stage(s)})" for s in reported_sequences()[1]]


# -- failures.json: the sequences without outputs, the stage each stopped at and why ---------------------------------
# The per-sequence stages in DAG order with their first output: the first missing, or a failure marker (an empty
# file or folder a chunk job left), is where a sequence failed (grip.workflow.dataset.collect_failures); its log
# is logs/<stage>/<dataset>/<sequence>.log. convert runs for the adapters only (canonical and synth files are read
# as they are), denoise_arms when arms.denoise is on; previews and export follow the hands.
STAGE_OUTPUTS = {
    "convert": "results/{dataset}/raw/{sequence}.h5",
    "clean_mesh": "results/{dataset}/meshes/{object}.ply",
    "ingest": "results/{dataset}/input/{sequence}.h5",
    "retarget_body": "results/{dataset}/anny/{sequence}.h5",
    "denoise_arms": "results/{dataset}/arms/{sequence}.h5",
    "sensors": "results/{dataset}/sensors/{sequence}",
    "predict_hands": "results/{dataset}/cnet/{sequence}.h5",
    "refine_hands": f"results/{{dataset}}/{REFINED}/{{sequence}}.h5",
    "retarget_hands": "results/{dataset}/hands/{sequence}.h5",
    "check_physics": "results/{dataset}/physics/{sequence}.json",
    "compute_metrics": "results/{dataset}/metrics/{sequence}.json",
    "render_preview": "results/{dataset}/previews/{sequence}.mp4",
    "export": f"results/{{dataset}}/export/{{sequence}}{EXPORT_SUFFIX}",
}
FAILURE_STAGES = tuple(
    stage
    for stage in STAGE_OUTPUTS
    if not (stage == "convert" and ADAPTER in ("synth", "canonical"))
    and not (stage == "denoise_arms" and not config["arms"]["denoise"])
    and not (stage.startswith("retarget_") and not RETARGET)
)
# What Snakemake logs when a run is stopped: Ctrl-C / SIGINT, and SIGTERM (it lets running jobs finish).
CANCEL_MESSAGES = {
    "Terminating processes on user request": "SIGINT",
    "Will exit after finishing currently running jobs": "SIGTERM",
}
RUN = {"started": None, "signal": None}  # this run's start (onstart) and the signal that stopped it


def note_run_start():
    """onstart: note the start time, and wrap the SIGINT and SIGTERM handlers so that a cancel is noted before
    Snakemake handles it (Snakemake calls onerror for a cancelled run too)."""
    import signal
    import time

    RUN["started"] = time.time()
    for signum in (signal.SIGINT, signal.SIGTERM):
        try:
            previous = signal.getsignal(signum)
            signal.signal(signum, _noting_handler(previous))
        except (ValueError, OSError, TypeError):  # not the main thread: onerror reads Snakemake's log instead
            pass


def _noting_handler(previous):
    import os
    import signal

    def handler(signum, frame):
        RUN["signal"] = RUN["signal"] or signal.Signals(signum).name
        if callable(previous):
            previous(signum, frame)
        elif previous == signal.SIG_DFL:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)

    return handler


def cancel_signal(logs):
    """The signal that stopped this run ("SIGINT", "SIGTERM"), or None when it stopped because jobs failed: the
    one noted by note_run_start's handlers, else the message Snakemake wrote for it into its log (``logs``)."""
    from pathlib import Path

    if RUN["signal"]:
        return RUN["signal"]
    for path in logs or ():
        try:
            text = Path(path).read_text(errors="replace")
        except (OSError, TypeError):
            continue
        for message, name in CANCEL_MESSAGES.items():
            if message in text:
                return name
    return None


def failure_stages(preview=True):
    """``stage:output pattern`` of each of FAILURE_STAGES (without render_preview: for a sequence not previewed)."""
    return [f"{name}:{STAGE_OUTPUTS[name]}" for name in FAILURE_STAGES if preview or name != "render_preview"]


def collected_failures(cancelled):
    """sequence id -> {"stage", "log", "error"} (+ "cancelled": true) of every planned sequence without outputs.
    One sequence whose record cannot be read gets an entry saying so; the others are still collected."""
    from grip.workflow.dataset import collect_failures

    failures, entries, card = {}, PLANNED, None
    if ADAPTER == "synth":  # no checkpoint here: read what the synth folder holds (nothing if synth failed)
        from pathlib import Path
        from grip.workflow.dataset import synth_failures

        card = Path(SYNTH_DIR, "card.json").is_file()
        try:
            entries = written_table(SYNTH_DIR)
            failures = synth_failures(DATASET, SYNTH_DIR, list(PLANNED))
        except Exception as exc:  # a corrupt card: every planned sequence is synth's failure
            entries, card = {}, False
            failures = {s: unreadable_entry("synth", f"logs/synth/{DATASET}.log", exc) for s in PLANNED}
    for sequence, entry in entries.items():
        try:
            stages = failure_stages(previewed(sequence))
            failures |= collect_failures(DATASET, {sequence: entry.object_id}, stages)
        except Exception as exc:
            failures[sequence] = unreadable_entry(None, None, exc)
    return {
        s: e if e.get("stage") == "synth" and card else explained(e, cancelled)  # synth's card says why, cancel or not
        for s, e in failures.items()
    }


def unreadable_entry(stage, log, exc):
    return {"stage": stage, "log": log, "error": f"the failure could not be read: {type(exc).__name__}: {exc}"}


def explained(entry, cancelled):
    """``entry`` with an error that says what happened: in a cancelled run, "cancelled" unless its stage really
    failed in this run (a log written since the start, holding an error that is not the interrupt itself: a job
    killed by the signal has no error in its log); a missing log says that the stage did not run."""
    import os
    from pathlib import Path

    stage, log = entry.get("stage"), entry.get("log")
    try:
        fresh = bool(log) and os.path.getmtime(log) >= (RUN["started"] or 0) - 1
        text = Path(log).read_text(errors="replace") if fresh else ""
    except (OSError, TypeError):
        fresh, text = False, ""
    failed = fresh and "KeyboardInterrupt" not in text and any("error" in line.lower() for line in text.splitlines())
    if cancelled and not failed:
        return entry | {"error": f"cancelled ({cancelled}) before {stage} finished", "cancelled": True}
    if log and not os.path.exists(log):
        return entry | {"error": f"no log: {stage} did not run (a job it needs failed, or was not run)"}
    if log and not text.strip() and fresh:
        return entry | {"error": f"{stage} stopped with an empty log"}
    return entry


def write_failures(logs=()):
    """FAILURES_JSON, atomically (no partial file is left behind): collected_failures; what cannot be collected
    is named in an entry of its own. Returns (the path, whether its content changed), or (None, False) when the
    folder cannot be written. An unchanged file is left as it is (its time too: nothing after it reruns)."""
    import json

    try:
        cancelled = cancel_signal(logs)
    except Exception:
        cancelled = None
    try:
        failures = collected_failures(cancelled)
    except Exception as exc:  # e.g. a stage table naming a removed stage; say so
        failures = {"(workflow)": unreadable_entry(None, None, exc)}
    try:
        from grip.files import atomic_write_bytes

        text = (json.dumps(failures, indent=1, default=str) + "\n").encode()
        if _read_bytes(FAILURES_JSON) == text:
            return FAILURES_JSON, False
        return str(atomic_write_bytes(FAILURES_JSON, text)), True
    except Exception as exc:
        warn(f"onerror: {FAILURES_JSON} cannot be written ({type(exc).__name__}: {exc})")
        return None, False


def _read_bytes(path):
    try:
        with open(path, "rb") as file:
            return file.read()
    except OSError:
        return None


def write_failures_file(path, log):
    """Rule failures: collected_failures of this run's table, atomically, and a line per failure in ``log``."""
    import json
    from grip.files import atomic_write_bytes

    failures = collected_failures(None)
    atomic_write_bytes(path, (json.dumps(failures, indent=1, default=str) + "\n").encode())
    with open(log, "w") as out:
        print(f"{len(failures)} sequences failed of {len(PLANNED)} planned", file=out)
        for sequence, entry in failures.items():
            print(f"{sequence}: {entry.get('stage')}: {entry.get('error')}", file=out)


def verify_upgrade(failures_json, out, log):
    """Rule verify: ``out`` (the counts) when no sequence the run asks for failed, else an error naming them (the
    planned sequences synth did not write are reported, not asked for)."""
    import json
    from pathlib import Path
    from grip.files import write_json

    failures = json.loads(Path(failures_json).read_text())
    asked = [s for s in sequences() if s in failures]
    with open(log, "w") as text:
        for sequence in asked:
            print(
                f"{sequence}: failed at {failures[sequence].get('stage')}: {failures[sequence].get('error')}", file=text
            )
    if asked:
        named = ", ".join(f"{s} ({failures[s].get('stage')})" for s in asked[:10]) + (" ..." if len(asked) > 10 else "")
        raise RuntimeError(f"{len(asked)} of {len(sequences())} sequences failed: {named}; see {failures_json}")
    write_json(out, {"sequences": len(sequences()), "failed": 0, "not_written_by_synth": len(failures)})


def report_after_failure(logs=()):
    """onerror: failures.json, then the dataset report with the sequences that failed (a --keep-going run
    finished what it could). Never raises: a hook's exception would hide Snakemake's own error."""
    import os
    import subprocess

    try:
        failures, changed = write_failures(logs)
        if not changed and _newer(REPORT_HTML, FAILURES_JSON):  # e.g. only verify failed; the report says it
            return
        command = ["grip", "report", "--results", f"results/{DATASET}", "--dataset", DATASET]
        command += ["--out", f"results/{DATASET}/report", *(["--failures", failures] if failures else [])]
        os.makedirs("logs", exist_ok=True)
        with open("logs/report_on_error.log", "w") as log:  # a list of words: no shell, nothing to quote
            subprocess.run([*command, *BODY_OPTIONS], stdout=log, stderr=subprocess.STDOUT, check=False)
    except (Exception, KeyboardInterrupt) as exc:  # a second Ctrl-C stops the report, not Snakemake's exit
        warn(f"onerror: the report after the failure was not written ({type(exc).__name__}: {exc})")


def _newer(path, than):
    import os

    try:
        return os.path.getmtime(path) >= os.path.getmtime(than)
    except OSError:
        return False


def warn(message):
    import sys

    try:
        print(message, file=sys.stderr)
    except Exception:
        pass


def synth_folder(wildcards):
    """For synth, its folder: the report lists its card's failed_sequences (planned, not written); else none."""
    return f"results/{wildcards.dataset}/synth" if ADAPTER == "synth" else []


# -- splits: training (train + validation) and evaluation (test) sequences ---------------------------
VALIDATION_SPLITS = ("val", "validation")


def _split_file():
    """sequence id -> split from train.split_file (checked at parse time against the planned table), or None."""
    from grip.workflow.dataset import read_split_file

    split_file = resolve_path(config["train"].get("split_file"))
    return read_split_file(split_file, PLANNED) if split_file else None


SPLIT_FILE = _split_file()


def splits():
    """sequence id -> split of table()'s sequences: the train.split_file's when given (ids it does not list have
    none), else the table's."""
    if SPLIT_FILE is not None:
        return {s: SPLIT_FILE.get(s) for s in table()}
    return {s: e.split for s, e in table().items()}


def split_sequences(*names):
    """Sequence ids whose split is one of ``names``, in table order."""
    return [s for s, split in splits().items() if split in names]


def train_sequences():
    """The training and validation sequences; ValueError when either split is empty."""
    ids = split_sequences("train", *VALIDATION_SPLITS)
    if not split_sequences("train") or not split_sequences(*VALIDATION_SPLITS):
        raise ValueError(
            f"train: dataset {DATASET!r} needs sequences in the 'train' and 'val' (or 'validation') splits"
            " (each sequence's own split, or train.split_file)"
        )
    return ids


def folder_above(name, key):
    """A params function: the path up to ``/<name>`` of the job's first ``key`` input
    (results/<dataset>/sensors from a sequence's shard folder), derived from the input.
    """

    def parent(wildcards, input):
        first = str(input[key][0] if isinstance(input[key], list) else input[key])
        return first[: first.rindex(f"/{name}/") + len(name) + 1]

    return parent


def training_sensors(wildcards):
    """An input function, so the splits are checked only when training is asked for: train + val sensors."""
    return sensors_of(train_sequences())


def sensors_of(sequences):
    """The sensors manifests of the chunks holding ``sequences`` (grip train reads results/<dataset>/sensors/)."""
    return manifests_of("sensors", sequences)


SENSORS_FOLDER = f"results/{DATASET}/sensors"


def trained(name):
    """A network trained by the `train` target on this dataset."""
    return f"results/{DATASET}/train/{name}/model.safetensors"


def evaluated_weights(name):
    """The weights `evaluate` reads: the configured ones (default: shipped), or the `train` target's."""
    return trained(name) if config["evaluate"]["weights"] == "trained" else WEIGHTS[name]


def training_config(name):
    return resolve_path(config["train"][name])


def variant_outputs():
    return [f"results/{DATASET}/train/variants/{v}/model.safetensors" for v in config["train"]["variants"]]


def training_options(wildcards):
    """grip train flags shared by every network (a list, for {params.options:q}): seed, device, no progress bar
    in logs, the body model, epochs, split file."""
    train = config["train"]
    options = ["--seed", str(config["seed"]), "--device", train["device"], "--no-progress"]
    options += ["--model", BODY["name"], "--gender", BODY["gender"], *BODY_OPTIONS]  # the shards' body model
    if train.get("epochs"):
        options += ["--epochs", str(train["epochs"])]
    if train.get("split_file"):
        options += ["--train-split", resolve_path(train["split_file"])]
    return options


# -- the evaluate target --------------------------------------------------------------------------
def test_sequences():
    return split_sequences(config["evaluate"]["split"])


def evaluate_inputs(wildcards):
    tests = test_sequences()
    if not tests:
        raise ValueError(
            f"evaluate: no sequence of dataset {DATASET!r} is in split {config['evaluate']['split']!r}"
            " (set evaluate.split, or train.split_file)"
        )
    return {
        "sequences": manifests_of("ingest", tests),
        "meshes": sorted({f"results/{DATASET}/meshes/{table()[s].object_id}.ply" for s in tests}),
        "train_sensors": sensors_of(split_sequences("train")),
        "cnet": evaluated_weights("cnet"),
        "rnet": evaluated_weights("rnet"),
        "anet": evaluated_weights("anet"),
        "variants": variant_outputs(),
    }


def evaluate_options(wildcards, input):
    """Variant rows (name=model file) and the perturbation switch (a list, for {params.options:q})."""
    names = list(config["train"]["variants"])
    options = [word for name, path in zip(names, input.variants) for word in ("--variant", f"{name}={path}")]
    if not config["evaluate"]["perturbation"]:
        options.append("--no-perturbation")
    if not config["evaluate"]["optimisation"]:
        options.append("--no-optimisation")
    if config["train"].get("split_file"):
        options += ["--split-file", resolve_path(config["train"]["split_file"])]
    return options


# -- the transfer target -------------------------------------------------------------------------


def transfer_outputs(wildcards):
    """An input function (checked only when `transfer` is asked for): the summaries of transfer.pairs;
    ValueError for a pair naming a sequence or object not in the dataset."""
    outputs = []
    entries, known_objects = table(), objects()
    for pair in config["transfer"]["pairs"]:
        if pair["sequence"] not in entries:
            why = " (synth did not write it: see its card.json)" if pair["sequence"] in PLANNED else ""
            raise ValueError(f"transfer.pairs: sequence {pair['sequence']!r} is not in dataset {DATASET!r}{why}")
        if pair["object"] not in known_objects:
            raise ValueError(f"transfer.pairs: object {pair['object']!r} is not an object of dataset {DATASET!r}")
        outputs.append(f"results/{DATASET}/transfer/{pair['sequence']}/{pair['object']}.json")
    return outputs
