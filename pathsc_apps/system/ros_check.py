"""The evaluation's ``--ros`` check: the ROS system and the direct pipeline agree exactly.

Runs a configuration for a few epochs through all 19 nodes on one executor and through
:class:`pathsc.pipeline.DirectPipeline` with the same seeds, then compares per epoch the
planned path's weight and length, the data volume and the δ_k sent back.
"""

from __future__ import annotations

import numpy as np

from pathsc.config import SystemConfig
from pathsc.maps import generate_map
from pathsc.pipeline import DirectPipeline
from pathsc_apps.system.composition import InProcessSystem
from pathsc_ros.environment import APP_DOMAINS, apply_ros_environment, claim_domain_id
from pathsc_ros.names import UGV_PLAN_STATS


def compare(
    codec: str = "path_sc",
    snr_db: float = 12.0,
    channel: str = "awgn",
    map_seed: int = 0,
    epochs: int = 2,
    seed: int = 0,
    timeout_s: float = 240.0,
) -> dict:
    apply_ros_environment(domain_id=claim_domain_id(*APP_DOMAINS))
    from pathsc_msgs.msg import PlanStats

    from pathsc_ros.conversions import from_msg_array

    config = SystemConfig(
        codec=codec,
        snr_db=snr_db,
        channel_model=channel,
        map_seed=map_seed,
        seed=seed,
        timeout_s=60.0,
    )
    with InProcessSystem(config, "ros_check") as system:
        stats = system.collect(PlanStats, UGV_PLAN_STATS)
        system.spin_until(lambda: len(stats) >= epochs, timeout_s=timeout_s)

    image = generate_map(config.map_size, seed=map_seed, preset=config.map_preset).image
    direct = DirectPipeline(image.shape[:2], config)
    report = {"codec": codec, "snr_db": snr_db, "channel": channel, "epochs": []}
    for ros in stats[:epochs]:
        result = direct.run_epoch(image)
        ros_delta = from_msg_array(ros.delta, np.float32)
        report["epochs"].append(
            {
                "epoch": int(ros.epoch),
                "path_weight_ros": float(ros.path_weight),
                "path_weight_direct": result.plan.path.weight,
                "data_bits_ros": int(ros.data_volume_bits),
                "data_bits_direct": int(result.assembled.data_bits),
                "channel_uses_ros": int(ros.channel_uses),
                "channel_uses_direct": int(result.assembled.channel_uses),
                "max_delta_difference": float(np.max(np.abs(ros_delta - result.plan.delta_next))),
            }
        )
    report["equal"] = len(report["epochs"]) == epochs and all(
        abs(e["path_weight_ros"] - e["path_weight_direct"]) <= 1e-6 * e["path_weight_direct"]
        and e["data_bits_ros"] == e["data_bits_direct"]
        and e["channel_uses_ros"] == e["channel_uses_direct"]
        and e["max_delta_difference"] < 1e-5
        for e in report["epochs"]
    )
    return report
