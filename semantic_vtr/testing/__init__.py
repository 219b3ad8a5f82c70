"""Test harness: isolated rclpy contexts, in-process node graphs and bag replay into them."""
from semantic_vtr.testing.ros import (GraphRunner, isolated_context, replay_bag,
                                      TopicCollector, unique_domain_id)

__all__ = ['GraphRunner', 'isolated_context', 'replay_bag', 'TopicCollector', 'unique_domain_id']
