"""Rockwell Logix: an L5X tag file holding a ``CAM`` array (``Master``, ``Slave`` REAL, ``SegmentType``
DINT, 0 = linear) for the MCCP instruction; values are 32-bit floats.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from prototype.errors import LawError

from .formats import CamTable, _fmt, _header_lines


def _float32_text(x: float) -> str:
    """The 32-bit float nearest ``x``, written with 9 significant digits (an exact round trip)."""
    s = _fmt(float(np.float32(x)), 9)
    mantissa, _, exponent = s.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + (f"e{exponent}" if exponent else "")


def _l5k_real(x: float) -> str:
    """L5K notation of a REAL, e.g. ``1.00000000e+002``."""
    mantissa, exponent = f"{float(np.float32(x)):.8e}".split("e")
    return f"{mantissa}e{int(exponent):+04d}"


def _write_rockwell(fh, text, values, meta, tag_name="CamPoints", **_) -> None:
    n = len(text[0])
    header = _header_lines(meta, "Master (REAL), Slave (REAL), SegmentType (DINT, 0 = linear)")
    description = " | ".join(header)
    root = ET.Element("RSLogix5000Content", {
        "SchemaRevision": "1.0", "TargetName": tag_name, "TargetType": "Tag", "ContainsContext": "true",
        "ExportOptions": "References NoRawData L5KData DecoratedData Context Dependencies ForceProtectedEncoding "
                         "AllProjDocTrans",
    })
    controller = ET.SubElement(root, "Controller", {"Use": "Context", "Name": "prototype"})
    tags = ET.SubElement(controller, "Tags", {"Use": "Context"})
    tag = ET.SubElement(tags, "Tag", {"Use": "Target", "Name": tag_name, "TagType": "Base", "DataType": "CAM",
                                      "Dimensions": str(n), "Constant": "false", "ExternalAccess": "Read/Write"})
    ET.SubElement(tag, "Description").text = description
    l5k = ",".join(f"[{_l5k_real(m)},{_l5k_real(s)},0]" for m, s in zip(values[0], values[1]))
    ET.SubElement(tag, "Data", {"Format": "L5K"}).text = f"[{l5k}]"
    data = ET.SubElement(tag, "Data", {"Format": "Decorated"})
    array = ET.SubElement(data, "Array", {"DataType": "CAM", "Dimensions": str(n)})
    for i in range(n):
        element = ET.SubElement(array, "Element", {"Index": f"[{i}]"})
        struct = ET.SubElement(element, "Structure", {"DataType": "CAM"})
        ET.SubElement(struct, "DataValueMember", {"Name": "Master", "DataType": "REAL", "Radix": "Float",
                                                  "Value": text[0][i]})
        ET.SubElement(struct, "DataValueMember", {"Name": "Slave", "DataType": "REAL", "Radix": "Float",
                                                  "Value": text[1][i]})
        ET.SubElement(struct, "DataValueMember", {"Name": "SegmentType", "DataType": "DINT", "Radix": "Decimal",
                                                  "Value": "0"})
    ET.indent(root, space=" ")
    fh.write('<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n')
    fh.write(f"<!-- {description.replace('--', '- -')} -->\n")
    fh.write(ET.tostring(root, encoding="unicode"))
    fh.write("\n")


def _read_rockwell(name: str, text: str) -> CamTable:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise LawError(f"cam table {name}: not valid XML ({exc})") from None
    tag = next((t for t in root.iter("Tag") if t.get("DataType") == "CAM"), None)
    if tag is None:
        raise LawError(f"cam table {name}: no Tag of DataType CAM")
    array = tag.find("Data[@Format='Decorated']/Array")
    if array is None:
        raise LawError(f"cam table {name}: tag {tag.get('Name')!r} has no decorated array data")
    rows = []
    for element in array.findall("Element"):
        members = {m.get("Name"): m.get("Value") for m in element.iter("DataValueMember")}
        try:
            rows.append((float(members["Master"]), float(members["Slave"]), int(members["SegmentType"])))
        except (KeyError, TypeError, ValueError):
            raise LawError(f"cam table {name}: element {element.get('Index')} lacks Master/Slave/SegmentType") \
                from None
    if len(rows) != int(array.get("Dimensions", len(rows))):
        raise LawError(f"cam table {name}: Dimensions={array.get('Dimensions')} but {len(rows)} elements")
    header = {}
    desc = tag.find("Description")
    if desc is not None and desc.text:
        for part in desc.text.split(" | "):
            if ":" in part:
                key, value = part.split(":", 1)
                header[key.strip()] = value.strip()
    data = np.array([r[:2] for r in rows], dtype=np.float32).astype(float).reshape(-1, 2)  # REAL: 32-bit
    return CamTable("rockwell", data[:, 0], data[:, 1], header=header,
                    extra={"segment_type": [r[2] for r in rows], "tag_name": tag.get("Name")})
