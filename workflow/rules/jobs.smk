# Each per-sequence stage's command for one sequence, as a grip batch job (grip.workflow.batch.BatchJob): its words,
# its own log (logs/<stage>/<dataset>/<sequence>.log), its outputs and the inputs it needs. The chunk rules
# (ingest.smk ... export.smk) run these for their sequences in one process.


def convert_job(sequence):
    """grip ingest of one sequence: the dataset's adapter writes results/<dataset>/raw/<sequence>.h5."""
    argv = ["ingest", "--adapter", ADAPTER, "--root", config["source"].get("root"), "--only", sequence]
    argv += ["--out", f"results/{DATASET}/raw", *adapter_options(), *source_frame_options(), *BODY_OPTIONS]
    return BatchJob(sequence, argv, seq_log("convert", sequence), (seq_file("raw", sequence, ".h5"),))


def ingest_job(sequence):
    """grip prepare: the pipeline's input (input hands, the cleaned mesh) from the canonical file."""
    source, out = raw_source(sequence), seq_file("input", sequence, ".h5")
    argv = ["prepare", source, "--out", out, "--mesh", sequence_mesh(sequence)]
    argv += ["--input-hands", config["input_hands"], *BODY_OPTIONS]
    return BatchJob(sequence, argv, seq_log("ingest", sequence), (out,), inputs=(source,))


def sensors_job(sequence):
    source, out = hands_file(sequence), seq_file("sensors", sequence)
    argv = ["sensors", source, "--mesh", sequence_mesh(sequence), "--out", out]
    argv += ["--hand-input", config["sensors"]["hand_input"], "--future", str(config["sensors"]["n_future"])]
    return BatchJob(
        sequence, [*argv, *BODY_OPTIONS], seq_log("sensors", sequence), (), folders=(out,), inputs=(source,)
    )


def anet_job(sequence):
    source, out = body_file(sequence), seq_file("arms", sequence, ".h5")
    argv = ["predict-stage", "anet", source, "--mesh", sequence_mesh(sequence), "--anet", WEIGHTS["anet"]]
    argv += ["--out", out, *BODY_OPTIONS]
    return BatchJob(sequence, argv, seq_log("denoise_arms", sequence), (out,), inputs=(source,))


def cnet_job(sequence):
    source, shards, out = hands_file(sequence), seq_file("sensors", sequence), seq_file("cnet", sequence, ".h5")
    argv = ["predict-stage", "cnet", source, "--shards", shards, "--cnet", WEIGHTS["cnet"], "--out", out]
    argv += ["--mirror", config["mirror"], *BODY_OPTIONS]
    return BatchJob(sequence, argv, seq_log("predict_hands", sequence), (out,), inputs=(source, shards))


def rnet_job(sequence):
    source, out = seq_file("cnet", sequence, ".h5"), seq_file(REFINED, sequence, ".h5")
    argv = ["predict-stage", "rnet", source, "--mesh", sequence_mesh(sequence), "--rnet", WEIGHTS["rnet"]]
    argv += ["--out", out, "--mirror", config["mirror"], *projection_options(), *BODY_OPTIONS]
    return BatchJob(sequence, argv, seq_log("refine_hands", sequence), (out,), inputs=(source,))


def projection_options():
    """The RNet stage's contact projection (config projection)."""
    projection = config["projection"]
    if not projection["enabled"]:
        return ["--no-projection"]
    return ["--smooth-sigma", str(projection["smooth_sigma"]), "--projection-margin-mm", str(projection["margin_mm"])]


def retarget_body_job(sequence):
    """grip retarget-body: Anny fitted to the prepared sequence (results/<dataset>/anny/)."""
    source, out = seq_file("input", sequence, ".h5"), seq_file("anny", sequence, ".h5")
    argv = ["retarget-body", source, "--out", out, *BODY_OPTIONS]
    return BatchJob(sequence, argv, seq_log("retarget_body", sequence), (out,), inputs=(source,))


def retarget_hands_job(sequence):
    """grip retarget-hands: RNet's fingers on Anny mapped onto the dataset's body (hands/), with its report."""
    generated, source = seq_file("generated", sequence, ".h5"), seq_file("input", sequence, ".h5")
    out, report = seq_file("hands", sequence, ".h5"), seq_file("retarget", sequence, ".json")
    argv = ["retarget-hands", generated, "--source", source, "--mesh", sequence_mesh(sequence), "--out", out]
    argv += ["--report", report, *BODY_OPTIONS]
    return BatchJob(sequence, argv, seq_log("retarget_hands", sequence), (out, report), inputs=(generated, source))


def physics_job(sequence):
    hands, given = seq_file("hands", sequence, ".h5"), seq_file("input", sequence, ".h5")
    summary, frames = seq_file("physics", sequence, ".json"), seq_file("physics", sequence, ".npz")
    physics = config["physics"]
    argv = ["check-physics", hands, "--mesh", sequence_mesh(sequence), "--out", summary, "--frames-npz", frames]
    argv += ["--every", str(physics["every"]), "--max-frames", str(physics["max_frames"])]
    argv += ["--max-supported", str(physics["max_supported"]), "--protocol", physics["protocol"]]
    argv += ["--input-hands", given]
    for key in ("input_max_frames", "input_max_supported"):
        argv += [] if physics[key] is None else [f"--{key.replace('_', '-')}", str(physics[key])]
    argv += BODY_OPTIONS
    return BatchJob(sequence, argv, seq_log("check_physics", sequence), (summary, frames), inputs=(hands, given))


def metrics_job(sequence):
    hands, given = seq_file("hands", sequence, ".h5"), seq_file("input", sequence, ".h5")
    summary, arrays = seq_file("metrics", sequence, ".json"), seq_file("metrics", sequence, ".npz")
    argv = ["metrics", hands, "--mesh", sequence_mesh(sequence), "--out", summary, "--npz", arrays]
    argv += ["--input-hands", given, *BODY_OPTIONS]
    return BatchJob(sequence, argv, seq_log("compute_metrics", sequence), (summary, arrays), inputs=(hands, given))


def render_job(sequence):
    given, hands = seq_file("input", sequence, ".h5"), seq_file("hands", sequence, ".h5")
    mp4, png = seq_file("previews", sequence, ".mp4"), seq_file("previews", sequence, ".png")
    argv = ["render", given, "--upgraded", hands, "--mesh", sequence_mesh(sequence), "--mp4", mp4, "--png", png]
    argv += ["--width", str(config["preview"]["width"]), "--height", str(config["preview"]["height"]), *BODY_OPTIONS]
    return BatchJob(sequence, argv, seq_log("render_preview", sequence), (mp4, png), inputs=(given, hands))


def export_job(sequence):
    hands, out = seq_file("hands", sequence, ".h5"), seq_file("export", sequence, EXPORT_SUFFIX)
    argv = ["export", hands, "--format", config["export"]["format"], "--out", out, *BODY_OPTIONS]
    files, folders = ((), (out,)) if EXPORT_IS_FOLDER else ((out,), ())
    return BatchJob(sequence, argv, seq_log("export", sequence), files, folders=folders, inputs=(hands,))
