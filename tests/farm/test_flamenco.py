"""Flamenco's job type (kerr_addon/farm_templates/kerr_sequence.js) compiled by Node.js with a
stand-in for Flamenco's ``author`` API: its tasks run the OpenJD template's commands, with the same
chunks and dependencies. Flamenco itself is not run (it cannot be installed here)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import pytest

from kerr_addon import farm

NODE_RUNNER = r"""
const fs = require("fs"), vm = require("vm");
const tasks = [];
const author = {
    Task: (name, type) => ({name, type, commands: [], deps: [],
                            addCommand(c) { this.commands.push(c); }, addDependency(t) { this.deps.push(t.name); }}),
    Command: (type, params) => Object.assign({type}, params),
};
const job = {settings: JSON.parse(process.argv[3]), addTask: (t) => tasks.push(t)};
vm.runInNewContext(fs.readFileSync(process.argv[2], "utf8") + "\ncompileJob(job);", {author, job, print: () => {}});
console.log(JSON.stringify(tasks.map(({name, type, commands, deps}) => ({name, type, commands, deps}))));
"""


def _openjd_commands(job: farm.FarmJob, shared: str) -> list[tuple[str, list[str]]]:
    """Every task of the OpenJD template, its arguments with the job's values filled in."""
    values = {"{{Param.SharedDir}}": shared, "{{Param.BlendFile}}": job.blend, "{{Param.RenderOutput}}": job.output,
              "{{Param.FrameDevice}}": job.frame_device}  # fmt: skip
    out = []
    for step in farm.job_template(job)["steps"]:
        space = step.get("parameterSpace", {}).get("taskParameterDefinitions")
        ranges = [(None, None)] if space is None else list(zip(space[0]["range"], space[1]["range"]))
        for a, b in ranges:
            args = []
            for arg in step["script"]["actions"]["onRun"]["args"]:
                for key, v in {**values, "{{Task.Param.First}}": str(a), "{{Task.Param.Last}}": str(b)}.items():
                    arg = arg.replace(key, v)
                args.append(arg)
            out.append((step["name"], args))
    return out


@pytest.mark.parametrize("grid_device, frame_device", [("CUDA", "AUTO"), ("CPU", "CPU")])
def test_the_flamenco_job_type_runs_the_openjd_commands(tmp_path, grid_device, frame_device):
    node = shutil.which("node")
    if node is None:
        pytest.skip("Node.js is not installed: the Flamenco job type is not compiled here")
    runner = tmp_path / "run.js"
    runner.write_text(NODE_RUNNER)
    shared = "/mnt/farm/shot"
    job = farm.FarmJob(name="Kerr shot", blend="shot.blend", output="render/shot_####", frame_start=1, frame_end=12,
                       frames_per_task=5, renders_per_task=4, grid_device=grid_device, frame_device=frame_device)  # fmt: skip
    settings = {"frames": "1-12", "frames_per_task": 5, "renders_per_task": 4, "grid_device": grid_device,
                "frame_device": frame_device, "render_output_path": f"{shared}/render/shot_####",
                "blendfile": f"{shared}/shot.blend"}  # fmt: skip
    js = os.path.join(farm.TEMPLATES, farm.FLAMENCO_JOB_TYPE)
    done = subprocess.run([node, str(runner), js, json.dumps(settings)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    tasks = json.loads(done.stdout)
    got = []
    for t in tasks:
        (cmd,) = t["commands"]
        assert (cmd["type"], cmd["exe"], cmd["exeArgs"], cmd["argsBefore"]) == ("blender-render", "{blender}", "-b", [])
        got.append(["-b", cmd["blendfile"]] + cmd["args"])  # Flamenco runs exe exeArgs argsBefore blendfile args
    assert got == [args for _, args in _openjd_commands(job, shared)]
    assert [t["type"] for t in tasks] == ["kerr-gpu"] + ["blender"] * 6
    assert [t["deps"] for t in tasks] == [[]] + [["plan-and-grids"]] * 3 + [["frames-1-5", "frames-6-10", "frames-11-12"]] * 3
    bad = subprocess.run([node, str(runner), js, json.dumps({**settings, "frames": "1,3"})], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and 'frames must be one range "first-last"' in bad.stderr
