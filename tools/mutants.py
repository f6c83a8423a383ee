"""The mutants of tools/mutate.py: each a small, plausible bug (module file, function, exact source
snippet, its replacement, description, the test selection that should kill it), and the test
selections they name. tools/mutate.py applies and runs them (its docstring says how)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

T_REF = "tests/kernels/test_reference_accuracy.py"
T_BB = "tests/kernels/test_blackbody_reference.py"
T_TEMP = "tests/kernels/test_disk_temperature_reference.py"
T_PIN = "tests/kernels/test_grid_pinned.py"
T_GRID_RULES = "tests/kernels/test_grid.py::test_mixed_fates_refine tests/kernels/test_grid.py::test_sky_deformation_bound tests/kernels/test_grid.py::test_sky_curvature_from_parent_points tests/kernels/test_grid.py::test_disk_rules"
T_DISK = "tests/kernels/test_disk.py"
T_COLOR = "tests/kernels/test_color.py"
T_SHADING = "tests/kernels/test_shading.py"
T_HASH = "tests/addon/test_content_hash.py tests/addon/test_content_hash_resolution.py"
T_SEQ = "tests/addon/test_sequence.py tests/addon/test_camera_sequence.py"
T_MOTION = "tests/kernels/test_motion.py"
T_SEQ_KEY = "tests/kernels/test_grid_key.py tests/kernels/test_plan.py::test_a_stored_grid_of_other_inputs_is_traced_again"
T_FUNCS = "tests/kernels/test_interpolation_funcs.py"
T_SEE = "tests/kernels/test_grid.py::test_full_refinement_reproduces_see_through_per_pixel_exactly tests/kernels/test_grid.py::test_see_through_grid_matches_per_pixel"
T_ORBIT = "tests/kernels/test_grid_store.py::test_an_orbit_needs_one_grid"
T_PATHS = "tests/kernels/test_paths.py tests/kernels/test_paths_summary.py tests/kernels/test_paths_aa.py"
T_STEREO = "tests/kernels/test_stereo.py"
T_AA = "tests/kernels/test_antialias.py tests/kernels/test_antialias_grid.py"
# Sequences, stored grids, tiers, the precision rule's bound, edge classes, viewport blending:
# tests against independent references (exact renders, stills, fresh bakes, numpy re-implementations).
T_SCHED = "tests/kernels/test_schedule_reference.py"
T_PLAN = "tests/kernels/test_plan.py"
T_KEYS = "tests/kernels/test_grid_key.py tests/kernels/test_plan.py"
T_STORE = "tests/kernels/test_grid_store.py tests/kernels/test_plan.py"
T_CLIQ = "tests/kernels/test_cli_quality.py"
T_ADDQ = "tests/addon/test_quality.py"
T_AP = "tests/kernels/test_autoprecision.py"
T_EDGE = "tests/kernels/test_edge_classes.py"
T_VIEW = "tests/kernels/test_viewport.py"
T_FARM = "tests/farm/test_farm_sim.py"


@dataclass
class Mutation:
    id: str
    file: str  # where the function lived when the entry was written
    function: str  # function (or "<module>" for a module-level statement)
    snippet: str  # exact source text inside the function
    replacement: str
    description: str
    tests: str  # pytest selection (space-separated node ids / paths)
    note: str = ""  # why a survivor is equivalent or accepted (filled in after a run)

    @property
    def module(self) -> str:
        """``metric`` (kernels/metric.py), ``grid.key`` (kernels/grid/key.py), ``addon.bridge``,
        ``bench.grid``: the file, named apart from its namesakes (kernels/grid/frame.py,
        kernels/viewport/frame.py)."""
        path = Path(self.file)
        top, *sub = path.parts[:-1]
        prefix = {"bench": "bench.", "kerr_addon": "addon."}.get(top, "")
        return prefix + ".".join([*sub] + ([] if path.stem == "__init__" else [path.stem]))


MUTATIONS = [
    # --- kernels/metric.py ------------------------------------------------------------------
    Mutation("M1", "kernels/metric.py", "kerr_delta", "r * r - type(r)(2.0) * r + a * a",
             "r * r - type(r)(2.0) * r - a * a", "Δ with −a² (sign flip)", T_REF),
    Mutation("M2", "kernels/metric.py", "kerr_rho2", "r * r + a * a * cos2", "r * r + a * cos2",
             "ρ² with a cos²θ instead of a² cos²θ", T_REF),
    Mutation("M3", "kernels/metric.py", "zamo_frame", "omega = type(r)(2.0) * a * r / sigma2",
             "omega = type(r)(2.0) * a / sigma2", "frame dragging ω missing a factor r", T_REF),
    Mutation("M4", "kernels/metric.py", "isco_radius", "r = 3.0 + z2 - np.sign(a) * root",
             "r = 3.0 + z2 + np.sign(a) * root", "ISCO: prograde/retrograde branch swapped",
             T_TEMP + "::test_isco_is_the_root_of_dE_dr"),
    Mutation("M5", "kernels/metric.py", "horizon_radius", "1.0 + float(np.sqrt(1.0 - a * a))",
             "1.0 + float(np.sqrt(1.0 - a * a * 0.99))", "horizon radius off by ~1% of √(1−a²)",
             "tests/kernels/test_metric.py " + T_REF),
    # --- kernels/geodesic.py ----------------------------------------------------------------
    Mutation("G1", "kernels/geodesic.py", "geodesic_rhs", "- two * a2 * cs * sn  # ∂Θ/∂θ",
             "+ two * a2 * cs * sn  # ∂Θ/∂θ", "∂Θ/∂θ: sign of the a² term", T_REF),
    Mutation("G2", "kernels/geodesic.py", "geodesic_rhs", "dph = (a * P * inv_delta - a + b / sin2) * inv_rho2",
             "dph = (a * P * inv_delta + a + b / sin2) * inv_rho2", "dφ/dσ: sign of the −a term", T_REF),
    Mutation("G3", "kernels/geodesic.py", "land_on_equator_from", "if wp.abs(dth) <= tol * type(h)(1.0e-3):",
             "if wp.abs(dth) <= tol * type(h)(1.0e2):", "disk-crossing stopping tolerance 10⁵× looser",
             T_REF + "::test_disk_hits_land_on_the_equator"),
    Mutation("G4", "kernels/geodesic.py", "escape_direction",
             "type(a)(2.0) * (one - cos_chi) / (sin_chi * r)", "type(a)(1.0) * (one - cos_chi) / (sin_chi * r)",
             "weak-field escape tail halved (2M → M)", T_REF),
    Mutation("G5", "kernels/geodesic.py", "error_ratio", "e = wp.abs(err[0]) / wp.abs(y[0])",
             "e = wp.abs(err[0]) / (wp.abs(y[0]) * type(tol)(100.0))",
             "step control: radial error 100× under-weighted", T_REF,
             note="accepted: the θ, φ and momentum components still bound every step, so the accuracy "
             "hardly moves (measured on the default reference set: medians and p90 unchanged, float64 sky "
             "max 1.23e-6 → 1.90e-6, φ max 4.6e-7 → 6.7e-7); killing it would need max bounds within 1.5× "
             "of the measured value."),
    Mutation("G6", "kernels/geodesic.py", "camera_ray", "e_f = type(r)(1.0) / (alpha + omega * varpi * n_ph)",
             "e_f = type(r)(1.0) / (alpha - omega * varpi * n_ph)", "camera ZAMO energy: sign of ω ϖ n_φ", T_REF),
    Mutation("G7", "kernels/geodesic.py", "rkck_step", "frac(h, 37, 378) * k1", "frac(h, 37, 377) * k1",
             "Cash–Karp 5th-order weight b₁ off by 0.3%", T_REF),
    Mutation("G8", "kernels/geodesic.py", "reflect_pole", "return wp.vector(y[0], -th, y[2] + pi, y[3], -y[4])",
             "return wp.vector(y[0], -th, y[2], y[3], -y[4])", "crossing the axis: φ not turned by π",
             T_REF + "::test_rays_through_the_spin_axis_match_reference"),
    Mutation("G9", "kernels/geodesic.py", "land_on_equator_from",
             "slope = -ys[4] / kerr_rho2(ys[0], wp.cos(ys[1]) * wp.cos(ys[1]), a)",
             "slope = ys[4] / kerr_rho2(ys[0], wp.cos(ys[1]) * wp.cos(ys[1]), a)",
             "disk landing: Newton slope dθ/dσ with the wrong sign", T_REF + "::test_disk_hits_land_on_the_equator"),
    Mutation("G10", "kernels/geodesic.py", "escape_direction", "vp = -b / (sigma_over_rho * wp.max(st, type(a)(1.0e-30)))",
             "vp = b / (sigma_over_rho * wp.max(st, type(a)(1.0e-30)))", "sky direction: sign of the φ component",
             T_REF),
    Mutation("G11", "kernels/geodesic.py", "trace_ray", "h = wp.min(h, type(a)(0.5) * y[0])",
             "h = wp.min(h, type(a)(2.0) * y[0])", "step cap 0.5 r → 2 r", T_REF,
             note="accepted (cost, not accuracy): the error control limits the steps anyway; on the default "
             "reference set float64 takes the same 17 416 steps with identical errors, float32 1% more steps "
             "(6930 vs 6862) with unchanged maxima (median sky error 5.0e-6 → 5.8e-6)."),
    Mutation("M6", "kernels/metric.py", "kerr_sigma2", "return ra * ra - a * a * delta * sin2",
             "return ra * ra + a * a * delta * sin2", "Σ²: sign of a²Δ sin²θ", T_REF),
    Mutation("M7", "kernels/metric.py", "photon_orbit_radius", "2.0 * (1.0 + float(np.cos(2.0 / 3.0 * np.arccos(s))))",
             "2.0 * (1.0 + float(np.cos(0.66 * np.arccos(s))))", "photon orbit radius slightly off (sets r_stop)",
             "tests/kernels/test_metric.py " + T_REF),
    # --- kernels/disk.py --------------------------------------------------------------------
    Mutation("D1", "kernels/disk.py", "novikov_thorne_flux", "B = dx - 1.5 * a * np.log1p(dx / x0)",
             "B = dx - 1.0 * a * np.log1p(dx / x0)", "Page–Thorne B(x): coefficient 3a/2 → a", T_TEMP),
    Mutation("D2", "kernels/disk.py", "flux_si", "return novikov_thorne_flux(r, a) * mdot_si * C_LIGHT**2 / r_g**2",
             "return novikov_thorne_flux(r, a) * mdot_si * C_LIGHT**2 / r_g**2 * 1.01", "physical flux 1% high",
             T_TEMP),
    Mutation("D3", "kernels/disk.py", "disk_temperature", "** 0.25", "** 0.26", "T = (F/σ)^0.26", T_TEMP),
    Mutation("D4", "kernels/disk.py", "wp_emitter_ut", "r32 - type(r)(3.0) * x + type(r)(2.0) * a",
             "r32 - type(r)(2.0) * x + type(r)(2.0) * a", "emitter u^t: 3√r → 2√r", T_DISK + " " + T_SHADING,
             note="(first run: survived with the selection test_disk_temperature_reference + test_blackbody_reference, "
             "which divide g out or take gT from the AOV by design; the redshift is checked in test_disk/test_shading)"),
    Mutation("D5", "kernels/disk.py", "wp_redshift_g", "return (one - cam_omega * b) /",
             "return (one + cam_omega * b) /", "redshift: camera frame-dragging factor sign",
             T_TEMP + "::test_rendered_disk_temperature_matches_quadrature " + T_SHADING),
    Mutation("D6", "kernels/disk.py", "emitter_energy", "return (r * x - 2.0 * x + a) / _circular_orbit_d(r, a)",
             "return (r * x - 2.0 * x - a) / _circular_orbit_d(r, a)", "circular-orbit E: sign of a", T_DISK),
    Mutation("D7", "kernels/disk.py", "temperature_lut", "r_grid = np.concatenate(([r0], r0 + np.geomspace(s_lo, s_hi, n - 1)))",
             "r_grid = np.concatenate(([r0], r0 + np.linspace(s_lo, s_hi, n - 1)))",
             "temperature LUT nodes uniform in r instead of geometric in r − r_isco",
             T_TEMP + "::test_rendered_disk_temperature_matches_quadrature"),
    # --- kernels/color.py -------------------------------------------------------------------
    Mutation("C1", "kernels/color.py", "_log_planck", "- 5.0 * np.log(lam_m)", "- 4.9 * np.log(lam_m)",
             "Planck: λ^-4.9 instead of λ^-5", T_BB),
    Mutation("C2", "kernels/color.py", "<module>", "C2 = H_PLANCK * C_LIGHT / K_BOLTZMANN",
             "C2 = H_PLANCK * C_LIGHT / K_BOLTZMANN * 1.01", "second radiation constant 1% off", T_BB),
    Mutation("C3", "kernels/color.py", "_spectrum_times_cmf", "return np.exp(log_b) @ cmf * CMF_STEP_M",
             "return np.exp(log_b[..., :-1]) @ cmf[:-1] * CMF_STEP_M", "CIE sum drops the 830 nm row", T_BB,
             note="equivalent within the quadrature error: Y changes by ≤ 1.0e-6 and (x, y) by ≤ 1.1e-7 over "
             "1000 K … 1e5 K, the size of changing the integration rule (rectangle sum vs Simpson: 5.3e-7 in Y)."),
    Mutation("C4", "kernels/color.py", "blackbody_log10_luminance", "out = (np.log(K_M * y) + safe[..., 0]) / np.log(10.0)",
             "out = (np.log(K_M * y) + safe[..., 0]) / np.log(10.5)", "log10 Y with the wrong base", T_BB),
    Mutation("C5", "kernels/color.py", "<module>", "SRGB_PRIMARIES_XY = ((0.64, 0.33), (0.30, 0.60), (0.15, 0.06))",
             "SRGB_PRIMARIES_XY = ((0.64, 0.33), (0.29, 0.60), (0.15, 0.06))", "sRGB green primary x 0.30 → 0.29",
             T_BB),
    # --- kernels/shading.py (per-hit functions) --------------------------------------------
    Mutation("S1", "kernels/shading.py", "disk_proper_temperature",
             "return ds.temp_T[k + 1] * (wp.float64(1.0) - f) + ds.temp_T[k + 2] * f",
             "return ds.temp_T[k + 1]", "temperature LUT: nearest node instead of linear",
             T_TEMP + "::test_rendered_disk_temperature_matches_quadrature"),
    Mutation("S2", "kernels/shading.py", "blackbody_color", "log10Y = ds.bb_log10Y[k] * (1.0 - f) + ds.bb_log10Y[k + 1] * f",
             "log10Y = ds.bb_log10Y[k]", "colour LUT: luminance not interpolated",
             T_BB + "::test_rendered_disk_colour_is_the_blackbody_at_gT"),
    Mutation("S3", "kernels/shading.py", "blackbody_color", "rgb = ds.bb_rgb[k] * (1.0 - wp.min(f, 1.0)) + ds.bb_rgb[k + 1] * wp.min(f, 1.0)",
             "rgb = ds.bb_rgb[k + 1] * (1.0 - wp.min(f, 1.0)) + ds.bb_rgb[k] * wp.min(f, 1.0)",
             "colour LUT: interpolation weights swapped", T_BB + "::test_rendered_disk_colour_is_the_blackbody_at_gT"),
    Mutation("S4", "kernels/shading.py", "disk_redshift", "if r < ds.r_isco:", "if r < ds.r_isco * 1.05:",
             "emission starts 5% outside the ISCO", T_TEMP + "::test_rendered_disk_temperature_matches_quadrature " + T_SHADING),
    Mutation("S5", "kernels/shading.py", "blackbody_color", "if T <= wp.float64(0.0):\n        return wp.vec3f(0.0, 0.0, 0.0)\n    x = (float(wp.log10(T))",
             "if T <= wp.float64(0.0):\n        return wp.vec3f(0.0, 0.0, 0.0)\n    x = (float(wp.log10(T * wp.float64(1.02)))",
             "colour looked up at 1.02 gT", T_BB + "::test_rendered_disk_colour_is_the_blackbody_at_gT"),
    # --- a moving camera (kernels/projection.py boost, kernels/shading.py sky) ---------------
    Mutation("MV1", "kernels/projection.py", "boost_look", "nf = (n + (gamma_k * nb) * beta - gamma * beta)",
             "nf = (n + (gamma_k * nb) * beta + gamma * beta)", "aberration towards the wrong side", T_MOTION),
    Mutation("MV2", "kernels/projection.py", "observer_doppler", "(gamma * (type(gamma)(1.0) - wp.dot(n, beta)))",
             "(gamma * (type(gamma)(1.0) + wp.dot(n, beta)))", "Doppler factor of the opposite motion", T_MOTION),
    Mutation("MV3", "kernels/shading.py", "sky_seen", "g4 = g2 * g2", "g4 = g2 * g", "sky beaming D³ instead of D⁴", T_MOTION),
    Mutation("MV4", "kernels/shading.py", "sky_seen", "d = blackbody_chroma(ds, g * T) - blackbody_chroma(ds, T)",
             "d = blackbody_chroma(ds, T) - blackbody_chroma(ds, T)", "black-body sky keeps its colour", T_MOTION),
    # --- kernels/grid/refine.py (refinement rule) -------------------------------------------
    Mutation("R1", "kernels/grid/refine.py", "interpolation_error", "return wp.max(twist, d) * type(scale)(0.125)",
             "return wp.max(twist, d) * type(scale)(0.0625)", "interpolation-error estimate halved", T_PIN),
    Mutation("R2", "kernels/grid/refine.py", "interpolation_error", "    if level.has_parent == 0:\n        return twist",
             "    if level.has_parent == 0:\n        return twist * type(scale)(0.125)",
             "coarsest level: twist divided by 8 like the parent estimate", T_PIN),
    Mutation("R3", "kernels/grid/refine.py", "parent_curvature", "return d_x + d_y", "return wp.max(d_x, d_y)",
             "curvature: max instead of sum of |D_x|, |D_y|", T_PIN + " " + T_GRID_RULES),
    Mutation("R4", "kernels/grid/refine.py", "refine_state", "if r_lo - dr <= rp.r_in or r_hi + dr >= rp.r_out:",
             "if r_lo <= rp.r_in or r_hi >= rp.r_out:", "disk-edge rule without the one-block margin",
             T_PIN + " " + T_GRID_RULES),
    Mutation("R5", "kernels/grid/refine.py", "refine_state",
             "        if error < type(error)(0.0) or error > rp.sky_bound:\n            return REFINED",
             "        if error > rp.sky_bound:\n            return REFINED", "sky: unknown error (−1) no longer refines",
             T_PIN + " " + T_GRID_RULES),
    Mutation("R6", "kernels/grid/refine.py", "refine_state",
             "        if f[0] == DISK or f[1] == DISK or f[2] == DISK or f[3] == DISK:\n            return REFINED_DISK_EDGE",
             "        if f[0] == DISK or f[1] == DISK or f[2] == DISK or f[3] == DISK:\n            return REFINED",
             "disk edge among the corners no longer dilates to the neighbours", T_PIN + " " + T_GRID_RULES),
    Mutation("R7", "kernels/grid/refine.py", "classify_block", "quarter = type(rp.sky_bound)(0.25)",
             "quarter = type(rp.sky_bound)(0.5)", "chart scale: mean θ̄ / r̄ doubled", T_PIN),
    # --- kernels/grid/block.py, kernels/frames/ (frames made from grids) ----------------------
    Mutation("F1", "kernels/grid/block.py", "interp_sky", "w[0] * wrap_pi(s0[1] - ref[1]) + w[1] * wrap_pi(s1[1] - ref[1])",
             "w[0] * (s0[1] - ref[1]) + w[1] * (s1[1] - ref[1])", "sky φ∞ of two corners not unwrapped (seam at φ∞ = 0)",
             T_FUNCS),
    Mutation("F2", "kernels/grid/block.py", "bilinear_weights", "return wp.vector((one - fx) * (one - fy), fx * (one - fy), (one - fx) * fy, fx * fy)",
             "return wp.vector((one - fx) * (one - fy), (one - fx) * fy, fx * (one - fy), fx * fy)",
             "bilinear weights of corners 10 and 01 swapped", T_FUNCS),
    Mutation("F3", "kernels/grid/block.py", "turned", "out.sky = wp.vector(r.sky[0], wrap_2pi(r.sky[1] + dphi))",
             "out.sky = wp.vector(r.sky[0], wrap_2pi(r.sky[1] - dphi))", "a reused grid turns the sky the wrong way",
             T_ORBIT),
    Mutation("F4", "kernels/grid/block.py", "turned",
             "out.behind_hit = wp.vector(r.behind_hit[0], wrap_2pi(r.behind_hit[1] + dphi), r.behind_hit[2], r.behind_hit[3])",
             "out.behind_hit = r.behind_hit", "a reused grid leaves the disk image behind a see-through disk unturned",
             T_ORBIT),
    Mutation("F5", "kernels/frames/shade.py", "disk_footprint", "half = wp.float64(0.5)\n    return r_c", "half = wp.float64(1.0)\n    return r_c",
             "disk texture footprint twice as wide", T_FUNCS),
    Mutation("F6", "kernels/frames/behind.py", "behind_color", "f = wp.vec4i(b.r0.behind_fate, b.r1.behind_fate, b.r2.behind_fate, b.r3.behind_fate)",
             "f = wp.vec4i(b.r0.behind_fate, b.r0.behind_fate, b.r2.behind_fate, b.r3.behind_fate)",
             "behind a see-through disk, corner 10 takes corner 00's fate", T_SEE,
             note="accepted: near-equivalent: only blocks whose corners see different fates behind the disk regroup, "
             "and their values still come from their own corners; the see-through grid frame against the per-pixel "
             "one (test_see_through_grid_matches_per_pixel's scene) is 0.529/255 mean |ΔsRGB| with and without it."),
    # --- kernels/paths (frames between grids) -----------------------------------------------
    Mutation("P1", "kernels/frames/blend.py", "disk_terms", "h = w * wp.vector(hc[0], wrap_pi(hc[1] - hc_1[1]), hc[2], hc[3])",
             "h = w * wp.vector(hc[0], hc[1] - hc_1[1], hc[2], hc[3])", "the disk hit's φ blended the long way round across φ = 0",
             T_FUNCS),
    Mutation("P2", "kernels/frames/blend.py", "unit_term", "return wp.vector(ws * wp.cos(ph), ws * wp.sin(ph), w * wp.cos(th))",
             "return wp.vector(ws * wp.cos(ph), ws * wp.sin(ph), wp.cos(th))",
             "sky directions blended with every grid's cos θ unweighted", T_FUNCS),
    Mutation("P3", "kernels/paths/summary.py", "stretched_corner", "rho_g = (1.0 - f) * read_radius(st, k0, rho, alpha, to_b) + f * read_radius(st, k1, rho, alpha, to_b)",
             "rho_g = read_radius(st, k0, rho, alpha, to_b)", "shadow stretch: radius not interpolated between angles",
             T_PATHS,
             note="accepted: near-equivalent at 64 walk angles: the fly-in's middle-frame error against its exact render "
             "(test_frames_between_grids_converge_with_the_measured_order) moves from 4.279, 2.678, 0.869, 0.168 to "
             "4.309, 2.675, 0.880, 0.169 /255 at h = 8, 4, 2, 1; killing it would need bounds within 1% of the measured value."),
    # --- kernels/stereo.py -------------------------------------------------------------------
    Mutation("ST1", "kernels/stereo.py", "ods_rays", "side = -np.cross(n, up)", "side = np.cross(n, up)",
             "ODS: the eyes swapped", T_STEREO),
    Mutation("ST2", "kernels/stereo.py", "ods_rays", "fade = np.cos(0.5 * math.pi *", "fade = np.cos(0.25 * math.pi *",
             "ODS pole merge fades to half the IPD, not to zero", T_STEREO),
    Mutation("ST3", "kernels/stereo.py", "eye_view", "shift_x += fac * stereo.ipd / settings.sensor_width_mm * lens / conv",
             "shift_x += fac * stereo.ipd / settings.sensor_width_mm * lens / conv * 0.5",
             "off-axis convergence: half Blender's frustum shift", T_STEREO),
    Mutation("ST4", "kernels/stereo.py", "blender_eye", "alpha = math.atan(0.5 * stereo.ipd / conv)",
             "alpha = math.atan(stereo.ipd / conv)", "toe-in: each eye turned by the whole IPD's angle", T_STEREO),
    # --- kernels/antialias.py ---------------------------------------------------------------
    Mutation("A1", "kernels/antialias.py", "class_edge_kernel",
             "if (front & (front - 1)) != 0 or (behind & (behind - 1)) != 0:", "if (front & (front - 1)) != 0:",
             "edge AA ignores mixed images behind a see-through disk", T_AA + " " + T_EDGE,
             note="accepted: near-equivalent: such a pixel's class also differs from a neighbour's, which marks it; "
             "measured on the see-through test scene: 262 edge pixels with and without it at 32x16, 3561 → 3553 at "
             "256x128 (mean error against a per-pixel 8x8 reference 1.4e-4 → 1.6e-4); on test_edge_classes.py's "
             "see-through scene (64x32, fully refined) the same edge pixels with and without it."),
    Mutation("A2", "kernels/antialias.py", "box_filter_kernel", "rgba[pixels[e]] = acc / float(kk)",
             "rgba[pixels[e]] = acc / float(kk + 1)", "edge AA box filter divides by k² + 1", T_AA),
    Mutation("A3", "kernels/antialias.py", "sub_cell_point", "x = type(proj.width)(float(p % shape.width)) + (type(proj.width)(float(s % k)) + half) * step",
             "x = type(proj.width)(float(p % shape.width)) + (type(proj.width)(float(s % k))) * step",
             "edge AA sub-pixel samples shifted half a cell left", T_AA),
    # --- kernels/viewport (free movement: the lattice of grids) ------------------------------
    Mutation("V1", "kernels/viewport/view.py", "corners", "((i + s, j), a * (1.0 - b)), ((i, j + s), (1.0 - a) * b)",
             "((i + s, j), (1.0 - a) * b), ((i, j + s), a * (1.0 - b))", "viewport: the weights of two corner grids swapped",
             "tests/kernels/test_viewport.py"),
    Mutation("V2", "kernels/viewport/view.py", "cell", "y = (theta / self.h_theta - 0.5) / s", "y = (theta / self.h_theta) / s",
             "viewport: θ cells off by half a row (nodes sit at (j + ½) h_θ)", "tests/kernels/test_viewport.py"),
    # --- kernels/autoprecision.py (the precision a camera gets) ------------------------------
    Mutation("AP1", "kernels/autoprecision.py", "predicted_error", "th = min(theta, math.pi - theta)", "th = theta",
             "a camera below the equator is not read from its mirror image in the matrix", "tests/kernels/test_autoprecision.py"),
    Mutation("AP2", "kernels/autoprecision.py", "predicted_error",
             "tols = sorted(t for p, t in _settings_of(table) if p == precision and t >= tolerance * (1.0 - 1e-9))",
             "tols = sorted((t for p, t in _settings_of(table) if p == precision and t >= tolerance * (1.0 - 1e-9)), reverse=True)",
             "a tolerance is judged by the loosest measured one, not the nearest", "tests/kernels/test_autoprecision.py"),
    Mutation("AP3", "kernels/autoprecision.py", "settle_frames", "return (c.safe, -cost.get(", "return (c.safe, cost.get(",
             "a sequence gets its cheapest frame's choice, not its most demanding one", "tests/kernels/test_autoprecision.py"),
    # --- kernels/textures.py (what an engine session keeps on the device) -------------------
    Mutation("TX1", "kernels/textures.py", "source_key", 'return ("file", os.path.realpath(name), st.st_size, st.st_mtime_ns)',
             'return ("file", os.path.realpath(name), st.st_size)',
             "a session keeps a sky file's old texture after the file is edited (same size)", "tests/kernels/test_session.py"),
    Mutation("TX2", "kernels/textures.py", "source_key", 'return ("array", hashlib.sha256(a.view(np.uint8)).hexdigest(), a.shape, a.dtype.str)',
             'return ("array", a.shape, a.dtype.str)', "a session keeps an image array's texture for another array of its shape",
             "tests/kernels/test_session.py"),
    Mutation("TX3", "kernels/textures.py", "make_disk_shading", 'source_key(source), r_in, r_out)', "source_key(source))",
             "a session keeps a disk texture made for other disk radii", "tests/kernels/test_session.py"),
    # --- kernels/io.py (a written result is whole or absent) --------------------------------
    Mutation("IO1", "kernels/io.py", "_write", "ok = out.close() and ok", "out.close()",
             "a failure on closing the file (a full disk) goes unreported: a truncated EXR stands as the result",
             "tests/addon/test_faults.py tests/kernels/test_session.py tests/addon/test_render_safety.py"),
    Mutation("IO2", "kernels/io.py", "_write",
             'tmp = f"{path}{TMP_MARK}{os.getpid()}-{threading.get_ident()}{os.path.splitext(path)[1]}"', "tmp = path",
             "written in place: a failed write destroys the previous result",
             "tests/addon/test_faults.py tests/kernels/test_session.py tests/addon/test_render_safety.py"),
    Mutation("IO3", "kernels/io.py", "srgb8_float32", "out = base[i] + step[i] * (bits >= threshold[i])",
             "out = base[i] + step[i] * (bits > threshold[i])",
             "the 8-bit encoding one float32 step late at every level change", "tests/kernels/test_color.py"),
    # --- bench/grid.py (a benchmark that timed the wrong renders) -----------------------------
    Mutation("BG1", "bench/grid.py", "bench_grid", "walls = render_wall_ms(scene, grid_settings, repeat)",
             "walls = render_wall_ms(scene, settings, repeat)",
             "the grid benchmark's render() walls timing per-pixel renders (a bug once found in it)",
             "tests/bench/test_grid_bench.py::test_the_grid_benchmark_times_grid_renders"),
    # --- kernels/cli_args.py, kernels/paths/schedule.py (options refused, not ignored) ---------
    Mutation("CL1", "kernels/cli_args.py", "check_unused_options",
             'given = [n for n in UNUSED_CAMERA_OPTIONS.get(args.projection, ()) if getattr(args, n) is not None]',
             "given = []", "--fov and the lens options silently ignored by a projection that does not read them",
             "tests/kernels/test_cli.py"),
    Mutation("CL2", "kernels/paths/schedule.py", "_uniform",
             "if error_bound is not None:", "if False:",
             "an error bound silently dropped when frames per grid are given too", "tests/kernels/test_paths.py"),
    # --- kerr_addon/farm (the job a farm runs) ----------------------------------------------
    Mutation("FM1", "kerr_addon/farm/__init__.py", "chunks", "return [(a, min(a + size - 1, last)) for a in range(first, last + 1, size)]",
             "return [(a, min(a + size - 2, last)) for a in range(first, last + 1, size)]",
             "a frame between two chunks is in neither (never rendered)", "tests/farm/test_openjd.py::test_the_template_and_its_requirements"),
    Mutation("FM2", "kerr_addon/farm/__init__.py", "_step", 'step["dependencies"] = [{"dependsOn": after}]', "pass",
             "steps without their dependencies (frames run before their grids are baked)",
             "tests/farm/test_openjd.py::test_the_template_and_its_requirements"),
    # --- kerr_addon/bridge.py, kerr_addon/bake.py (what a bake is keyed on) -----------------
    Mutation("B1", "kerr_addon/bridge.py", "bake_input",
             '        "camera": [float(f"{scene.camera.r:.6g}"), round(scene.camera.theta, 6), round(scene.camera.phi, 6)],\n',
             "", "the camera left out of the bake's content hash (a moved camera reuses a stale frame)", T_HASH),
    Mutation("B2", "kerr_addon/bake.py", "run_frame", "if is_current(one.path, one.content_hash):",
             "if os.path.exists(one.path):",
             "resume skips any existing frame whatever its hash (changed settings keep old frames)", T_HASH),
    Mutation("SQ1", "kernels/grid/key.py", "grid_key", '        "spin": res.spin,\n', "",
             "a stored grid is keyed without the spin (another spin's grid is reused)", T_SEQ_KEY),
    Mutation("SQ2", "kernels/grid/key.py", "grid_key", '        "through": bool(grid.through),\n', "",
             "a stored grid is keyed without the disk's transparency (an opaque grid has no behind values)", T_SEQ_KEY),
    Mutation("SQ3", "kernels/paths/plan.py", "same_run", "return max(abs(p - q) for p, q in zip(la, lb)) <= LOOK_TOL",
             "return True", "a turning camera's frames share one grid schedule (a pinhole grid is traced for one orientation)",
             T_SEQ),
    Mutation("B3", "kerr_addon/bridge.py", "file_digest", "digest = _digests[key] = h.hexdigest()",
             "digest = _digests[key] = key[0]", "file inputs keyed on their path, not their content", T_HASH),
    Mutation("B4", "kerr_addon/bridge.py", "bake_input", '"spin": scene.spin,', '"spin": round(scene.spin, 2),',
             "spin rounded to 2 digits in the hash (a = 0.999 and 0.9999 share a bake)", T_HASH),
    Mutation("B5", "kerr_addon/bridge.py", "settings_params", 'if name != "device" and not', 'if name not in ("device", "tolerance") and not',
             "the integrator tolerance left out of the hash", T_HASH),
    Mutation("B6", "kerr_addon/bridge.py", "file_digest", "key = (os.path.realpath(path), st.st_size, st.st_mtime_ns)",
             "key = (os.path.realpath(path), st.st_size)", "an edited file of the same size keeps its old digest",
             T_HASH),
    # --- kernels/paths/schedule.py (the error-bound schedule, frames between grids) --------
    Mutation("PS1", "kernels/paths/schedule.py", "test_span", "split = error - baseline > error_bound",
             "split = error - baseline > 1.5 * error_bound", "a span is kept while its middle frame adds up to 1.5 bounds", T_SCHED),
    Mutation("PS2", "kernels/paths/schedule.py", "test_span", "baseline = max(self._baseline[i], self._baseline[j])",
             "baseline = self._baseline[i] + self._baseline[j]", "a span's baseline is the sum of its grids' own errors (spans kept over the bound)", T_SCHED),
    Mutation("PS3", "kernels/paths/schedule.py", "test_span", "baseline = max(self._baseline[i], self._baseline[j])",
             "baseline = min(self._baseline[i], self._baseline[j])", "a span's baseline is the better grid's error (more grids than the bound needs)", T_SCHED),
    Mutation("PS4", "kernels/paths/schedule.py", "split", "return self.split(i, m, error_bound) + [m] + self.split(m, j, error_bound)",
             "return [m] + self.split(m, j, error_bound)", "after a split the first half is never judged again", T_SCHED),
    Mutation("PS5", "kernels/paths/schedule.py", "test_span", "if j - i < 2 or self.keys[i] == self.keys[j]:",
             "if j - i < 3 or self.keys[i] == self.keys[j]:", "spans of two steps are kept without a test", T_SCHED),
    Mutation("PS6", "kernels/paths/schedule.py", "_probe_error", "return float(np.abs(got - exact).mean())",
             "return float(np.abs(got - exact).mean()) / 2.0", "span errors measured at half their size", T_SCHED),
    Mutation("PS7", "kernels/paths/schedule.py", "exact_probes", "textures = self._textures(k)", "textures = self._textures(0)",
             "a span's middle frame judged against the exact trace of the path's first camera", T_SCHED),
    Mutation("PS8", "kernels/paths/schedule.py", "_blend", "bf.generate(alpha, phi - a.built_phi, phi - b.built_phi)",
             "bf.generate(alpha, phi - b.built_phi, phi - b.built_phi)", "the first grid of a span turned by the second grid's φ offset", T_SCHED),
    Mutation("PS9", "kernels/paths/schedule.py", "_blend", "phi = self.scenes[k].camera.phi", "phi = self.scenes[i].camera.phi",
             "every frame of a span turned to its first key frame's φ", T_SCHED),
    Mutation("PS10", "kernels/paths/schedule.py", "_alpha", "e = np.array([math.log(ck.r / ci.r), ck.theta - ci.theta])",
             "e = np.array([math.log(ck.r / ci.r), 0.0])", "where a frame lies between its grids: its θ ignored", T_SCHED),
    Mutation("PS11", "kernels/paths/schedule.py", "_alpha", "d = np.array([math.log(cj.r / ci.r), cj.theta - ci.theta])",
             "d = np.array([cj.r / ci.r - 1.0, cj.theta - ci.theta])", "where a frame lies between its grids: the segment linear in r, not ln r", T_SCHED),
    Mutation("PS12", "kernels/paths/schedule.py", "_alpha",
             "return float(np.clip(e @ d / n2, 0.0, 1.0)) if n2 > 0.0 else (k - i) / (j - i)", "return (k - i) / (j - i)",
             "where a frame lies between its grids: by its frame number, not its camera", T_SCHED),
    Mutation("PS13", "kernels/paths/schedule.py", "PathRenderer.render", "self._render_span(i, j, j == keys[-1],",
             "self._render_span(i, j, False,",
             "the path's last frame is never rendered", T_SCHED),
    Mutation("PS14", "kernels/paths/schedule.py", "_uniform", "return sorted(set(range(0, n, int(frames_per_grid))) | {n - 1})",
             "return sorted(set(range(0, n, int(frames_per_grid))))", "frames per grid: no grid at the last frame", T_SCHED),
    Mutation("PS15", "kernels/paths/schedule.py", "grid", "same = [g for x, g in self.grids.items() if self.keys[x] == key]",
             "same = [g for x, g in self.grids.items() if x <= k]", "a key frame reuses an earlier key frame's grid whatever its key", T_SCHED),
    # --- kernels/paths/plan.py (a sequence's plan, its frames' headers, resume) -------------
    Mutation("PL1", "kernels/paths/plan.py", "plan_id", '"bound": error_bound, ', "",
             "a plan kept when only its error bound changed", T_PLAN),
    Mutation("PL2", "kernels/paths/plan.py", "plan_id", "{layer: inp.content_hash for layer, inp in v.items()}", "sorted(v)",
             "a plan keyed on its frame numbers, not its frames' inputs", T_PLAN),
    Mutation("PL3", "kernels/paths/plan.py", "frame_is_done",
             "header.get(HASH_KEY) == plan.frame_hash(frame, layer) and header.get(SEQUENCE_KEY)",
             "header.get(HASH_KEY) == plan.frame_hash(frame, layer) or header.get(SEQUENCE_KEY)",
             "a frame counts as done when its hash or its plan entry matches", T_PLAN),
    Mutation("PL4", "kernels/paths/plan.py", "write_plan", 'if old.data.get("id") == pid:', 'if old.data.get("frame_start") == order[0]:',
             "an existing plan of the same first frame is kept whatever its inputs", T_PLAN),
    Mutation("PL5", "kernels/paths/plan.py", "_write_frame", "bf = made.renderer.frame(frame - i, 0, j - i)",
             "bf = made.renderer.frame(frame - i, 0, j - i, antialias=False)", "stored-grid frames without their edge samples", T_PLAN),
    Mutation("PL6", "kernels/paths/plan.py", "ensure_grid", 'folder.put(entry["key"], grid)', "pass",
             "a grid the frames step traces is not stored (traced again by every span)", T_PLAN),
    Mutation("PL7", "kernels/paths/plan.py", "_settings_key", 'if f.name not in ("device", "look")}',
             'if f.name not in ("device", "look", "samples")}', "frames of other edge samples share a run (made with the run's first frame's)", T_PLAN),
    Mutation("PL8", "kernels/paths/plan.py", "bake_frames", "if not frame_is_done(plan, f, layer):", "if True:",
             "resume makes every frame again", T_PLAN),
    # --- kernels/grid/key.py, store.py (what a stored grid is filed and found under) ---------
    Mutation("GK1", "kernels/grid/key.py", "grid_key", '        "max_steps": res.max_steps,\n', "",
             "a stored grid is keyed without the step limit", T_KEYS),
    Mutation("GK2", "kernels/grid/key.py", "grid_key", 'if f.name != "phi"}', 'if f.name not in ("phi", "theta")}',
             "a stored grid is keyed without the camera's θ", T_KEYS),
    Mutation("GK3", "kernels/grid/key.py", "grid_key", '"levels": [grid.min_level, grid.max_level],', '"levels": [grid.max_level],',
             "a stored grid is keyed without its coarsest level", T_KEYS),
    Mutation("GK4", "kernels/grid/key.py", "grid_key", '        "disk_radii": list(res.disk_radii) if res.disk_radii is not None else None,\n', "",
             "a stored grid is keyed without the disk's radii", T_KEYS),
    Mutation("GK5", "kernels/grid/key.py", "grid_key", '        "precision": grid.variant.precision,\n', "",
             "a stored grid is keyed without its precision", T_KEYS),
    Mutation("GK6", "kernels/grid/key.py", "grid_key", "if not (f.name in UNKEYED_WHEN_NONE",
             'if f.name != "fov_deg" and not (f.name in UNKEYED_WHEN_NONE', "a stored grid is keyed without the lens's field of view", T_KEYS),
    Mutation("GK7", "kernels/grid/key.py", "grid_levels", "lo if settings.min_level is None else settings.min_level", "(settings.min_level or lo)",
             "min_level = 0 read as the default coarsest level", T_KEYS),
    Mutation("GK8", "kernels/grid/key.py", "grid_levels", "hi if settings.max_level is None else settings.max_level", "hi",
             "max_level of the settings ignored", T_KEYS),
    Mutation("GK9", "kernels/grid/key.py", "content_hash", "json.dumps(key, sort_keys=True)", "json.dumps(sorted(key))",
             "a grid's hash of its key's names, not its values (every grid one file)", T_KEYS),
    Mutation("GS1", "kernels/grid/store.py", "load", 'if content_hash(meta["key"]) != content_hash(want):', "if False:",
             "a stored grid loaded whatever key it was saved under", T_STORE),
    Mutation("GS2", "kernels/grid/store.py", "load", 'grid.built_phi = float(meta["phi"])', "grid.built_phi = 0.0",
             "a loaded grid forgets the φ it was traced at (its frames turned wrongly)", T_STORE),
    Mutation("GS3", "kernels/grid/store.py", "GridMemory.put", "while self.max_grids is not None and len(self._grids) > self.max_grids:",
             "while self.max_grids is not None and len(self._grids) >= self.max_grids:",
             "a grid memory keeps one grid fewer than asked (the frames step loads grids again)", T_FARM),
    # --- kernels/quality.py, kernels/cli.py (--quality and explicit flags) ------------------
    Mutation("Q1", "kernels/quality.py", "knobs", "out = {k: given.get(k) for k in KNOBS}", "out = dict(given)",
             "a tier leaves the knobs it does not name at their old values", T_CLIQ + " " + T_ADDQ),
    Mutation("Q2", "kernels/quality.py", "knobs", 'out["samples"] = int(given.get("samples", 1))', 'out["samples"] = int(given.get("samples", 4))',
             "a tier without edge samples gets 4", T_CLIQ + " " + T_ADDQ),
    Mutation("Q3", "kernels/cli.py", "apply_quality", "explicit = vars(given.parse_known_args(argv[1:])[0])",
             "explicit = vars(given.parse_known_args(argv[2:])[0])", "the flag right after the command loses to --quality", T_CLIQ),
    Mutation("Q4", "kernels/cli.py", "apply_quality", "if knob not in explicit:", "if knob not in explicit or value is not None:",
             "--quality wins over an explicit flag for every knob the tier names", T_CLIQ),
    Mutation("Q5", "kernels/cli.py", "_settle_precision",
             'if getattr(args, "quality", None) and "precision" not in getattr(args, "quality_explicit", ()):',
             'if getattr(args, "quality", None):', "with --quality an explicit unsafe precision is replaced, not kept and warned about", T_CLIQ),
    Mutation("Q6", "kernels/cli.py", "main", "apply_quality(args, sys.argv[1:] if argv is None else argv)",
             "apply_quality(args, sys.argv[1:])", "the explicit flags read from the process's argv, not the command's", T_CLIQ),
    # --- kerr_addon (the add-on's Quality tier and its knobs) --------------------------------
    Mutation("AQ1", "kerr_addon/bridge.py", "set_quality_knobs", 'k.samples = int(knobs["samples"])', "pass",
             "the add-on's tier leaves the edge samples as they were", T_ADDQ),
    Mutation("AQ2", "kerr_addon/bridge.py", "set_quality_knobs", ', ("deform_bound", "deform_bound_auto", "deform_bound")', "",
             "the add-on's tier leaves the deformation bound as it was", T_ADDQ),
    Mutation("AQ3", "kerr_addon/bridge.py", "set_quality_knobs", "if knobs[knob] is not None:", "if knobs[knob]:",
             "the add-on's tier leaves a knob it sets to 0 (min_level 0) at its old value", T_ADDQ),
    Mutation("AQ4", "kerr_addon/bridge.py", "set_quality_knobs", "setattr(k, auto, knobs[knob] is None)",
             "setattr(k, auto, getattr(k, auto) and knobs[knob] is None)", "the add-on's tier never turns a knob's Auto back on", T_ADDQ),
    Mutation("AQ5", "kerr_addon/bridge.py", "bake_input", "min_level=None if k.grid_min_level_auto else int(k.grid_min_level),",
             "min_level=None if k.grid_min_level_auto else (int(k.grid_min_level) or None),", "the add-on's coarsest level 0 baked as the default", T_ADDQ),
    Mutation("AQ6", "kerr_addon/bridge.py", "bake_input", "deform_bound=None if k.deform_bound_auto else float(k.deform_bound),",
             "deform_bound=None,", "the add-on's deformation bound never reaches the bake", T_ADDQ),
    # --- kernels/autoprecision.py (the rule's bound: half a pixel) -----------------------------
    Mutation("AP4", "kernels/autoprecision.py", "choose", "safe = err is not None and err <= bound", "safe = err is not None and err < bound",
             "a setting that moves the image by exactly half a pixel is not safe", T_AP),
    Mutation("AP5", "kernels/autoprecision.py", "<module>", "PIXEL_FRACTION = 0.5", "PIXEL_FRACTION = 0.75",
             "the rule's bound three quarters of a pixel", T_AP),
    Mutation("AP6", "kernels/autoprecision.py", "choose", "if err is not None and err <= bound:", "if err is not None and err <= 2.0 * bound:",
             "the automatic choice accepts a setting that moves the image by up to a whole pixel", T_AP),
    Mutation("AP7", "kernels/autoprecision.py", "_bracket", "return min(lo, hi), max(lo, hi)", "return lo, lo",
             "only the matrix cell below the camera is read (not the bracketing ones)", T_AP),
    Mutation("AP8", "kernels/autoprecision.py", "choose", 'if safe or source == "explicit":', 'if safe or source != "auto":',
             "a tier's unsafe precision kept (with a warning) instead of raised", T_AP + " " + T_CLIQ),
    Mutation("AP9", "kernels/autoprecision.py", "predicted_error",
             'if w["fate_off_edge"] > 0.0 or w["unresolved_excess"] > 0.0 or w["nonfinite"]:', 'if w["nonfinite"]:',
             "a setting that changed fates off the edges in the matrix is judged by its image shift alone", T_AP),
    # --- kernels/antialias.py (edge classes) -------------------------------------------------
    Mutation("E1", "kernels/antialias.py", "class_edge_kernel", "ny = y + wp.where(q == 2, -1, wp.where(q == 3, 1, 0))",
             "ny = y + wp.where(q == 2, -1, 0)", "grid edge classes: the pixel below is not compared", T_EDGE),
    Mutation("E2", "kernels/antialias.py", "class_edge_kernel", "if classes[ny * w + nx] != c:",
             "if (classes[ny * w + nx] & 255) != (c & 255):", "grid edge classes: neighbours compared in front of a see-through disk only", T_EDGE),
    Mutation("E3", "kernels/antialias.py", "class_edge_kernel", "nx = (nx + w) % w", "nx = nx",
             "grid edge classes: a 360° image's seam not wrapped", T_EDGE),
    Mutation("E4", "kernels/antialias.py", "image_class", "bit += 1", "bit += 0",
             "edge classes: the disk's image order (photon rings) not told apart", T_EDGE),
    Mutation("E5", "kernels/antialias.py", "record_class", "(1 << (8 + image_class(r.behind_fate, r.behind_hit)))",
             "(1 << (8 + image_class(r.behind_fate, r.hit)))", "edge classes: the image behind a see-through disk given the front hit's order", T_EDGE,
             note="accepted: near-equivalent: in test_edge_classes.py's see-through scene 209 lattice points see the disk "
             "twice; the image behind has the other order than the front one at 205 of them and the same at 4: the bug "
             "relabels the 209 alike, and the 4 lie where classes differ anyway (the same edge pixels with and without it)."),
    Mutation("E6", "kernels/frames/sample.py", "block_class", "record_class(b.r0) | record_class(b.r1) | record_class(b.r2) | record_class(b.r3)",
             "record_class(b.r0) | record_class(b.r1) | record_class(b.r2)", "a grid pixel's class without its block's fourth corner", T_EDGE),
    Mutation("E7", "kernels/antialias.py", "neighbour", "ny = i // w + q // 3 - 1", "ny = i // w",
             "per-pixel edges: the rows above and below not compared", T_EDGE),
    Mutation("E8", "kernels/antialias.py", "edge_kernel", "if rays[n].fate != f or rays[n].behind_fate != b:", "if rays[n].fate != f:",
             "per-pixel edges: what lies behind a see-through disk not compared", T_EDGE + " " + T_AA),
    # --- kernels/frames/blend.py (the blend between grids: the viewport's lattice nodes) --------
    Mutation("VF1", "kernels/frames/blend.py", "blend_finish", "out.b = bl.b_sum * inv", "out.b = bl.b",
             "viewport: the disk shaded with one grid's photon b (its redshift) between nodes", T_VIEW),
    Mutation("VF2", "kernels/frames/blend.py", "sky_terms", "c = unit_term(w, th, ph)", "c = unit_term(type(w)(1.0), th, ph)",
             "blend: sky directions blended with equal weights (the viewport's nodes, a path's two grids)", T_VIEW + " " + T_PATHS),
    Mutation("VF3", "kernels/frames/blend.py", "blend_add", "out.cov = bl.cov + w * s.cov", "out.cov = bl.cov + s.cov",
             "viewport: fate coverages summed unweighted", T_VIEW),
    Mutation("VF4", "kernels/frames/blend.py", "blend_finish", "out.rq = bl.rq_sum * inv", "out.rq = bl.rq",
             "blend: the disk footprint's corners from one grid", T_VIEW + " " + T_PATHS,
             note="accepted: near-equivalent: the corners' (r, φ) set only the texture filter's box (measured on the "
             "viewport's former view_kernel, the same arithmetic now in kernels/frames/blend.py): the black-body view "
             "of test_between_nodes_the_photons_are_blended_not_one_grids is bitwise unchanged, its smooth-texture view "
             "moves by 0.024/255 mean sRGB (3/255 at most, in 27% of the pixels)."),
    Mutation("RN1", "kernels/paths/schedule.py", "run", "stack += [(m, j), (i, m)]", "stack += [(i, m), (m, j)]",
             "one-pass schedule and render: the right half of a split span first", T_SCHED),
    Mutation("RN2", "kernels/paths/schedule.py", "_take", "bf = self._held.pop((k, k, k), None)", "bf = self._held.pop((i, i, i), None)",
             "one-pass schedule and render: a span's end frame taken from its first key frame's test", T_SCHED),
    Mutation("RN3", "kernels/paths/schedule.py", "run", "self._render_span(i, j, j == n - 1, on_frame, aovs, beauty_dtype)\n                if j != n - 1 and keep_going is not None and not keep_going(self):\n                    break\n        finally",
             "self._render_span(i, j, False, on_frame, aovs, beauty_dtype)\n                if j != n - 1 and keep_going is not None and not keep_going(self):\n                    break\n        finally",
             "one-pass schedule and render: the path's last frame never made", T_SCHED),
    Mutation("PS16", "kernels/paths/schedule.py", "_probe_looks", "looks.numpy()[self.probe_pixels]",
             "looks.numpy()[: len(self.probe_pixels)]", "the exact probes traced for other pixels than the frames are read at", T_SCHED),
    Mutation("LV1", "kernels/grid/lattice.py", "classify", "if self.wrap and level == 0 and level < self.max_level:",
             "if False:", "a 360° grid from level 0 judged by its pole corners alone (misses the hole and the disk)",
             "tests/kernels/test_grid_key.py"),
    Mutation("VF5", "kernels/frames/blend.py", "disk_terms",
             "h = w * wp.vector(hc[0], wrap_pi(hc[1] - hc_1[1]), hc[2], hc[3])",
             "h = w * wp.vector(hc[0], type(w)(0.0), hc[2], hc[3])", "viewport: the disk hit's φ between nodes the first grid's", T_VIEW),
    Mutation("VF6", "kernels/frames/blend.py", "sky_terms", "cq = unit_term(w, ts[q], ps[q])", "cq = unit_term(type(w)(1.0), ts[q], ps[q])",
             "blend: the sky footprint's corner directions blended with equal weights", T_VIEW + " " + T_PATHS,
             note="accepted: near-equivalent on sky that every grid sees (measured on the viewport's former view_kernel, "
             "the same arithmetic now in kernels/frames/blend.py): the node grids' directions there differ by "
             "less than the filter box, so the mean over the box moves little; measured on the two blend tests' sky "
             "pixels: 6.8e-5 → 1.1e-4 linear mean from the weighted blend of the single-grid views (FINE lattice), "
             "1.0e-4 → 1.9e-4 from the node's own grid 3% of a cell from it (the grids' spread there: 3.2e-3, mostly "
             "the other fates each grid sees at those pixels)."),
    Mutation("VF7", "kernels/frames/behind.py", "behind_add", "return c_b + m * c", "return c_b + c",
             "viewport: what lies behind a see-through disk summed over the grids unweighted", T_VIEW),
    # --- the examples of docs/MUTATION.md's audit (the bug classes the tests above were written for) ---
    Mutation("X1", "kernels/paths/schedule.py", "_blend", "bf.generate(alpha, phi - a.built_phi, phi - b.built_phi)",
             "bf.generate(alpha, phi - a.built_phi, phi - a.built_phi)", "the second grid of a span turned by the first grid's φ offset", T_SCHED),
    Mutation("X2", "kernels/grid/key.py", "grid_key", '        "tolerance": res.tolerance,\n', "",
             "a stored grid reused although traced at another tolerance", T_KEYS),
    Mutation("X3", "kernels/paths/plan.py", "plan_id", '"frames_per_grid": frames_per_grid,', "",
             "a plan kept when only its frames per grid changed", T_PLAN),
    Mutation("X4", "kernels/paths/plan.py", "frame_is_done",
             " and header.get(SEQUENCE_KEY) == plan.sequence_entry(frame, layer)", "",
             "a stored frame kept after its plan changed", T_PLAN),
    Mutation("X5", "kerr_addon/bridge.py", "set_quality_knobs", '("tolerance", "tolerance_auto", "tolerance"), ', "",
             "the add-on's tier leaves the tolerance at its old value", T_ADDQ),
    Mutation("X6", "kernels/autoprecision.py", "choose", "bound = PIXEL_FRACTION * pixel", "bound = pixel",
             "automatic precision accepts a setting that moves the image by up to a whole pixel", T_AP),
    Mutation("X7", "kernels/antialias.py", "class_edge_kernel", "ny = y + wp.where(q == 2, -1, wp.where(q == 3, 1, 0))", "ny = y",
             "grid frames' edge classes ignore vertical neighbours", T_EDGE),
    Mutation("X8", "kernels/frames/blend.py", "blend_finish",
             "out.hc = wp.vector(h[0] * inv, wrap_2pi(bl.hc[1] + h[1] * inv), h[2] * inv, h[3] * inv)", "out.hc = bl.hc",
             "the viewport shades the disk between lattice nodes with one grid's photon", T_VIEW),
]
