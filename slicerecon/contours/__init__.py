"""Contours: polyline primitives on ``(n, 2)`` curves (:mod:`.curves`) and the closed,
oriented, nested contours of every slice of a stack in mm (:mod:`.slices`), by marching
squares on the padded mask, smoothed within the band its pixels allow."""

from .slices import (Contour, StackContours, contours_from_loops, roi_contours, slice_contours,
                     stack_contours)

__all__ = ["Contour", "StackContours", "contours_from_loops", "roi_contours", "slice_contours",
           "stack_contours"]
