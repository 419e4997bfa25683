"""The own-candidate observation fields are the robot's best candidate by its fused score."""

import numpy as np

import envs
from envs.observations import INDEX


def test_candidate_fields_are_the_best_fused_candidate():
    env = envs.parallel_env("lookalikes", max_cycles=30)
    try:
        obs, _ = env.reset(seed=4)
        seen = 0
        for _ in range(30):
            obs, *_ = env.step({a: np.array([0.2, 0.3], np.float32) for a in env.agents})
            if not env.agents:
                break
            lam = env._fused.feature_weights
            for j, agent in enumerate(env.possible_agents):
                m = env._measurements[j]
                o = obs[agent]
                if len(m.boxes) == 0:
                    assert o[INDEX["cand_visible"]] == 0 and o[INDEX["cand_h"]] == 0
                    continue
                seen += 1
                fused = m.scores @ lam[j]
                k = int(np.argmax(fused))
                x, y, w, h = m.boxes[k]
                assert o[INDEX["cand_visible"]] == 1
                np.testing.assert_allclose(
                    o[INDEX["cand_score"]], np.clip(fused[k] / 2, -1, 1), atol=1e-6)
                np.testing.assert_allclose(
                    [o[INDEX[f]] for f in ("cand_cx", "cand_cy", "cand_w", "cand_h")],
                    [(x + w / 2) / 128, (y + h / 2) / 96, w / 128, h / 96], atol=1e-6)
        assert seen > 10
    finally:
        env.close()
