import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def numpy_metrics(img: np.ndarray, bits: int = 8, low: float = 0.05, high: float = 0.95):
    """Plain numpy reference of paper Eq. 2-3 (the slower reference lives in the tests only)."""
    k = (1 << bits) - 1
    if img.ndim == 3:
        r, g, b = (img[..., i].astype(np.int64) for i in range(3))
        img = (54 * r + 183 * g + 19 * b + 128) >> 8
    h = np.bincount(img.ravel().astype(np.int64), minlength=k + 1).astype(np.float64)
    n = h.sum()
    j = np.arange(k + 1)
    s = (((j - k / 2) / (k / 2)) ** 3 * h).sum() / n
    t_low, t_high = int(np.floor(k * low)), int(np.floor(k * high))
    return s, h[: t_low + 1].sum() / n, h[t_high:].sum() / n, (j * h).sum() / (n * k), int(n)


# Markers (pyproject.toml's [tool.pytest.ini_options] registers them); `scripts/test.sh --fast` runs
# `-m "not slow"`, CI's `.ci/run` everything. By file: the whole file is of that kind.
MODULE_MARKS = {
    "test_camera.py": ("camera", "slow"),
    "test_onnx.py": ("network", "slow"),
    "test_longrun.py": ("slow",),
    "test_accuracy.py": ("network",),
    "test_fusion.py": ("network",),
    "test_stereo.py": ("network",),
}
# The tests that take 1.5 s or more on two cores (as pytest --durations measures them), by name.
SLOW = {
    "test_ray_engine_gives_the_same_result",
    "test_depth_cli_runs_the_exported_graph",
    "test_killed_eval_resumes_to_the_same_result",
    "test_fit_learns_which_way_to_go",
    "test_image_warp_video_mode_matches_pairs",
    "test_eval_runs_sgm_with_its_ablations",
    "test_eval_writes_the_pinned_results_report_and_figures",
    "test_eval_passes_the_stereo_switches_to_the_model",
    "test_two_process_gloo_training_with_torchrun",
    "test_camera_run_refuses_to_mix_with_an_earlier_run",
    "test_opencvs_own_warnings_stay_quiet",
    "test_sigint_stops_a_rendering_pool_promptly_and_quietly",
    "test_cars_in_the_ego_lane_stay_ahead",
    "test_compiled_model_matches_eager_and_compile_is_checked",
    "test_the_cli_survives_any_arguments",
    "test_from_pretrained_takes_the_context_the_weights_were_trained_with",
    "test_street_furniture_adds_kerbside_objects_and_leaves_the_rest_of_the_scene",
    "test_dataset_show_names_videos_by_their_folder",
    "test_fixed_renders_single_and_dual",
    "test_demo_on_the_generated_scene_writes_figures_and_summary",
    "test_tunnel_entry_darkens_the_view_and_night_has_over_120_db",
    "test_moderate_lighting_is_the_same_scene_with_a_narrower_range",
    "test_cli_runs_and_reports_bad_arguments",
    "test_scenes_are_seeded_and_span_ten_stops_or_more",
    "test_the_policy_on_random_layouts",
    "test_depth_cli_writes_the_apis_disparity_for_both_fusions",
    "test_an_image_too_large_for_memory_is_a_memory_error_not_an_abort",
    "test_an_interrupted_training_resumes_to_the_uninterrupted_weights",
    "test_generation_resumes_to_the_same_result",
    "test_a_million_steps_in_constant_memory",
    "test_middlebury_videos_have_exact_motion_and_ground_truth",
    "test_closed_loop_on_a_static_scene_does_not_drift_or_oscillate",
    "test_defects_the_fuzz_found_stay_fixed",
    "test_demo_on_memorial_when_the_data_is_present",
    "test_cache_resumes_and_refuses_other_settings",
    "test_training_resumes_to_the_same_weights_and_log",
    "test_the_worlds_default_size_is_one_setting_for_the_api_and_the_cli",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        for mark in MODULE_MARKS.get(item.path.name, ()):
            item.add_marker(getattr(pytest.mark, mark))
        if item.originalname in SLOW or "camera" in item.originalname:
            item.add_marker(pytest.mark.slow)
        if "camera" in item.originalname:
            item.add_marker(pytest.mark.camera)


@pytest.fixture(scope="session")
def shipped_model():
    """The shipped network in float32, loaded once for the session (tests that only call it)."""
    from dualexpo.stereo import DualExposureStereo

    return DualExposureStereo.from_pretrained(precision="float32")
