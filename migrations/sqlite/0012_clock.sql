-- The on-board clock of a pass built from frames that carry a reception time too: the median
-- over the frames of (reception − on-board) [s], the largest deviation from it [s] and the
-- number of frames; the samples are stored at on-board time + offset. NULL without reception
-- times (the samples keep the on-board time).
ALTER TABLE passes ADD COLUMN clock_offset_s REAL;
ALTER TABLE passes ADD COLUMN clock_spread_s REAL;
ALTER TABLE passes ADD COLUMN clock_frames INTEGER;
