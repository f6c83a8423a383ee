// SPDX-License-Identifier: GPL-3.0-or-later
//
// Flamenco 3 job type for a Kerr black-hole sequence on stored grids (docs/FARM.md). NOT TESTED:
// Flamenco could not be installed where this was written; the same three steps run by the OpenJD
// runtime are tested (tests/farm/test_openjd.py), and each command here is the OpenJD template's.
//
// Install: copy this file into the `scripts/` folder next to `flamenco-manager`. Submit from
// Blender's Flamenco add-on with the job type "Kerr Sequence (stored grids)". The grid task has the
// task type "kerr-gpu": list it in the `task_types` of the GPU workers' flamenco-worker.yaml only
// (task_types: [blender, kerr-gpu, ...]); for a farm without GPUs set Grid Device to CPU and let
// every worker take "kerr-gpu" tasks.

const JOB_TYPE = {
    label: "Kerr Sequence (stored grids)",
    description: "Plan and grids on a GPU worker, sky frames in chunks, then the render in chunks",
    settings: [
        { key: "frames", type: "string", required: true,
          eval: "f'{C.scene.frame_start}-{C.scene.frame_end}'",
          description: "Frame range: one range, first-last (the plan covers the scene's range)" },
        { key: "frames_per_task", type: "int32", default: 10, propargs: {min: 1}, visible: "submission",
          description: "Sky frames made per Frames task" },
        { key: "renders_per_task", type: "int32", default: 5, propargs: {min: 1}, visible: "submission",
          description: "Frames rendered per Render task" },
        { key: "grid_device", type: "string", default: "CUDA", choices: ["CUDA", "CPU"], visible: "submission",
          description: "CUDA: the grid task fails on a worker without CUDA; CPU: it traces on the CPU" },
        { key: "frame_device", type: "string", default: "AUTO", choices: ["AUTO", "CPU", "CUDA"], visible: "submission",
          description: "Where sky frames are made (AUTO: CUDA where the worker has it)" },
        { key: "render_output_path", type: "string", subtype: "file_path", required: true, visible: "submission",
          eval: "bpy.path.abspath(C.scene.render.filepath)",
          description: "Render output ('#' is the frame number), on the shared storage" },
        { key: "blendfile", type: "string", required: true, visible: "web",
          description: "The .blend, on the shared storage (its bake folder must be blend-relative)" },
    ]
};

// The --python-expr of each step: the add-on's operators, as in kerr_addon/farm/__init__.py.
function pythonExpr(statements) {
    return ["--python-exit-code", "1", "--python-expr", ["import bpy"].concat(statements).join("; ")];
}

function device(name) {
    return `bpy.ops.kerr.farm_device(device='${name}')`;
}

function blenderTask(name, type, blendfile, args) {
    const task = author.Task(name, type);
    task.addCommand(author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "-b",
        argsBefore: [],
        blendfile: blendfile,
        args: args,
    }));
    return task;
}

function range(frames) {
    const m = /^\s*(-?\d+)\s*-\s*(-?\d+)\s*$/.exec(`${frames}`);
    if (!m) {
        throw `frames must be one range "first-last", got "${frames}"`;
    }
    return [parseInt(m[1]), parseInt(m[2])];
}

function chunks(first, last, size) {
    let out = [];
    for (let a = first; a <= last; a += size) {
        out.push([a, Math.min(a + size - 1, last)]);
    }
    return out;
}

function compileJob(job) {
    const s = job.settings;
    const [first, last] = range(s.frames);
    if (s.frames_per_task < 1 || s.renders_per_task < 1) {
        throw "frames per task and renders per task must be at least 1";
    }

    // Step 1: the plan and every grid (GPU).
    const grids = blenderTask("plan-and-grids", "kerr-gpu", s.blendfile, pythonExpr([
        device(s.grid_device), "bpy.ops.kerr.sequence_plan()", "bpy.ops.kerr.sequence_bake_grids()"]));
    job.addTask(grids);

    // Step 2: sky frames in chunks, after the grids.
    let frameTasks = [];
    for (const [a, b] of chunks(first, last, s.frames_per_task)) {
        const t = blenderTask(`frames-${a}-${b}`, "blender", s.blendfile, pythonExpr([
            device(s.frame_device), `bpy.ops.kerr.sequence_bake_frames(frame_start=${a}, frame_end=${b})`]));
        t.addDependency(grids);
        job.addTask(t);
        frameTasks.push(t);
    }

    // Step 3: Blender renders in chunks, after every sky frame; Bake on Render reuses them.
    for (const [a, b] of chunks(first, last, s.renders_per_task)) {
        const args = pythonExpr([device(s.frame_device), "bpy.context.scene.kerr.bake_on_render = True"]).concat(
            ["-o", s.render_output_path, "-s", `${a}`, "-e", `${b}`, "-a"]);
        const t = blenderTask(`render-${a}-${b}`, "blender", s.blendfile, args);
        for (const f of frameTasks) {
            t.addDependency(f);
        }
        job.addTask(t);
    }
}
