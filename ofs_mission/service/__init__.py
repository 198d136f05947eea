"""The field workstation service: missions down, frames up during flight, feedback back (``ofs serve``)."""
