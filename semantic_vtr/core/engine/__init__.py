"""The graph's stages, without ROS: each node wraps one, and the in-process pipeline drives them
all in the graph's order (:class:`RepeatEngine`)."""
from semantic_vtr.core.engine.detection_stage import DetectionStageConfig, make_detector
from semantic_vtr.core.engine.following_stage import (FollowingStage, FollowingStageConfig,
                                                      taught_path)
from semantic_vtr.core.engine.localization_stage import (LocalizationStage,
                                                         LocalizationStageConfig)
from semantic_vtr.core.engine.mapping_stage import MappingStage, MappingStageConfig
from semantic_vtr.core.engine.repeat_engine import (keyframe_matrices, REPEAT_SYSTEMS,
                                                    RepeatConfigs, repeat_configs,
                                                    RepeatEngine)
from semantic_vtr.core.engine.slam_stage import SlamStage, SlamStageConfig, SlamStep

__all__ = ['DetectionStageConfig', 'make_detector', 'FollowingStage', 'FollowingStageConfig',
           'taught_path', 'LocalizationStage', 'LocalizationStageConfig', 'MappingStage',
           'MappingStageConfig', 'keyframe_matrices', 'REPEAT_SYSTEMS', 'RepeatConfigs',
           'repeat_configs', 'RepeatEngine', 'SlamStage', 'SlamStageConfig', 'SlamStep']
