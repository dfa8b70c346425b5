"""YAML helpers shared by the env configs and the agents' configs."""

from __future__ import annotations

import yaml

__all__ = ["key_lines"]


def key_lines(text: str) -> dict:
    """{key path tuple: 1-based line} for every mapping key and sequence item of a YAML text."""
    out: dict = {}

    def walk(node, path):
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                p = path + (k.value,)
                out[p] = k.start_mark.line + 1
                walk(v, p)
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                p = path + (i,)
                out[p] = v.start_mark.line + 1
                walk(v, p)

    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return out
    if root is not None:
        walk(root, ())
    return out
