// The colour scheme shared with `warehouse render`. Generated from warehouse/palette.py
// by `python -m warehouse.palette --write`; edit that file, not this one.

export const PALETTE = {
  "cells": {
    "floor": "#f8fafc",
    "grid": "#cbd5e1",
    "shelf": "#78350f",
    "shelf_edge": "#451a03",
    "desk": "#dbeafe",
    "desk_edge": "#2563eb",
    "goal": "#dcfce7",
    "goal_edge": "#16a34a",
    "human": "#e11d48",
    "human_head": "#fff1f2",
    "near_human": "#111827",
    "text": "#0f172a",
    "panel": "#ffffff"
  },
  "statuses": {
    "idle": "#64748b",
    "queued": "#94a3b8",
    "assigned": "#d97706",
    "picking": "#2563eb",
    "delivering": "#9333ea",
    "returning": "#0d9488",
    "completed": "#16a34a",
    "cancelled": "#6b7280",
    "failed": "#dc2626"
  }
};
