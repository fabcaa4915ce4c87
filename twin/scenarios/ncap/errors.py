"""The one error type of the OpenSCENARIO / OpenDRIVE reader."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from lxml import etree


class ScenarioError(ValueError):
    """A scenario file the twin cannot run: the message names the element (or parameter), the file and,
    where known, the line.

    Parameters
    ----------
    message : str
        What is wrong.
    path : Path or str, optional
        The file.
    line : int, optional
        The line in that file (lxml's ``sourceline``).
    """

    def __init__(self, message: str, path: Optional[Path | str] = None, line: Optional[int] = None) -> None:
        where = ""
        if path is not None:
            where = f" ({path}" + (f", line {line}" if line is not None else "") + ")"
        super().__init__(message + where)
        self.path, self.line = path, line


def at(element, message: str) -> ScenarioError:
    """A :class:`ScenarioError` located at an lxml ``element`` (its document's file and its line)."""
    tree = element.getroottree()
    return ScenarioError(message, tree.docinfo.URL, element.sourceline)


def read_xml_root(path: Path, tag: str, what: str):
    """The root element of the XML file ``path``, which must be ``<tag>``; ``what`` names the format in messages.

    A missing or malformed file and a wrong root are a :class:`ScenarioError` (with the line where known).
    """
    try:
        root = etree.parse(str(path)).getroot()
    except (OSError, etree.XMLSyntaxError) as err:
        raise ScenarioError(f"cannot read the {what} file: {err}", Path(path)) from None
    if root.tag != tag:
        raise at(root, f"root element <{root.tag}> is not <{tag}>")
    return root
