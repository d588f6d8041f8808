//! Recorded episodes: RGB as PNG, depth as 16-bit PNG, and `episode.json` with the stamps,
//! intrinsics and robot states. `svm record` writes them; the camera's `replay` backend plays
//! them back.

use std::path::{Path, PathBuf};

use image::{ImageBuffer, Luma, Rgb};
use serde::{Deserialize, Serialize};
use shm_types::{Intrinsics, RgbdFrame, RobotState, MAX_HEIGHT, MAX_WIDTH};

/// One recorded frame; image paths are relative to the recording's folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordedFrame {
    /// The camera's frame number.
    pub sequence: u64,
    /// Its capture stamp (ns, `CLOCK_MONOTONIC`).
    pub capture_ns: u64,
    /// The RGB PNG, relative to the recording folder.
    pub rgb: String,
    /// The 16-bit depth PNG, relative to the recording folder.
    pub depth: String,
}

/// One recorded robot state (reported, as the pipeline saw it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordedState {
    /// When the state was read (ns).
    pub stamp_ns: u64,
    /// Joint positions, in `RobotState` order.
    pub position: [f64; 9],
    /// Joint velocities, in `RobotState` order.
    pub velocity: [f64; 9],
}

/// `episode.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recording {
    /// Frame width (pixels).
    pub width: u32,
    /// Frame height (pixels).
    pub height: u32,
    /// fx, fy, cx, cy (pixels).
    pub intrinsics: [f64; 4],
    /// Metres per depth unit.
    pub depth_scale_m: f64,
    /// Every frame, in order.
    pub frames: Vec<RecordedFrame>,
    /// Every robot state, in order.
    pub robot_states: Vec<RecordedState>,
}

/// Why a recording could not be written or read.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum RecordingError {
    #[error("cannot write {path}: {message}")]
    Write { path: PathBuf, message: String },
    #[error("cannot read recording {path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("recording {path}: {problem}")]
    Invalid { path: PathBuf, problem: String },
}

/// Writes a recording as frames arrive.
pub struct Recorder {
    dir: PathBuf,
    recording: Option<Recording>,
    states: Vec<RecordedState>,
}

impl Recorder {
    /// A recorder writing into `dir` (created).
    pub fn new(dir: &Path) -> Result<Self, RecordingError> {
        std::fs::create_dir_all(dir.join("frames")).map_err(|e| RecordingError::Write {
            path: dir.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(Self {
            dir: dir.to_path_buf(),
            recording: None,
            states: Vec::new(),
        })
    }

    /// Records a robot state.
    pub fn add_state(&mut self, s: &RobotState) {
        self.states.push(RecordedState {
            stamp_ns: s.stamp_ns,
            position: s.position,
            velocity: s.velocity,
        });
    }

    /// Writes the frame's images and notes it.
    pub fn add_frame(&mut self, frame: &RgbdFrame) -> Result<(), RecordingError> {
        let h = frame.header;
        let (w, hh) = (h.width, h.height);
        let n = h.pixels();
        let k = h.intrinsics;
        let rec = self.recording.get_or_insert_with(|| Recording {
            width: w,
            height: hh,
            intrinsics: [k.fx, k.fy, k.cx, k.cy],
            depth_scale_m: h.depth_scale_m,
            frames: Vec::new(),
            robot_states: Vec::new(),
        });
        let rgb_name = format!("frames/{:06}_rgb.png", h.sequence);
        let depth_name = format!("frames/{:06}_depth.png", h.sequence);
        let rgb: ImageBuffer<Rgb<u8>, Vec<u8>> =
            ImageBuffer::from_raw(w, hh, frame.rgb[..3 * n].to_vec()).ok_or_else(|| {
                RecordingError::Write {
                    path: self.dir.join(&rgb_name),
                    message: "frame size".into(),
                }
            })?;
        let depth: ImageBuffer<Luma<u16>, Vec<u16>> =
            ImageBuffer::from_raw(w, hh, frame.depth[..n].to_vec()).ok_or_else(|| {
                RecordingError::Write {
                    path: self.dir.join(&depth_name),
                    message: "frame size".into(),
                }
            })?;
        for (name, result) in [
            (&rgb_name, rgb.save(self.dir.join(&rgb_name))),
            (&depth_name, depth.save(self.dir.join(&depth_name))),
        ] {
            result.map_err(|e| RecordingError::Write {
                path: self.dir.join(name),
                message: e.to_string(),
            })?;
        }
        rec.frames.push(RecordedFrame {
            sequence: h.sequence,
            capture_ns: h.capture_ns,
            rgb: rgb_name,
            depth: depth_name,
        });
        Ok(())
    }

    /// Writes `episode.json`; returns how many frames were recorded.
    pub fn finish(mut self) -> Result<usize, RecordingError> {
        let path = self.dir.join("episode.json");
        let Some(mut rec) = self.recording.take() else {
            return Err(RecordingError::Write {
                path,
                message: "no frame was recorded".into(),
            });
        };
        rec.robot_states = std::mem::take(&mut self.states);
        let text = serde_json::to_string_pretty(&rec).map_err(|e| RecordingError::Write {
            path: path.clone(),
            message: e.to_string(),
        })?;
        std::fs::write(&path, text).map_err(|e| RecordingError::Write {
            path,
            message: e.to_string(),
        })?;
        Ok(rec.frames.len())
    }
}

/// A recording loaded for replay.
pub struct Replay {
    /// The recording's index.
    pub recording: Recording,
    /// Every frame's RGB8.
    pub rgb: Vec<Vec<u8>>,
    /// Every frame's depth.
    pub depth: Vec<Vec<u16>>,
}

impl Replay {
    /// Loads `dir/episode.json` and every frame it names, checking sizes.
    pub fn load(dir: &Path) -> Result<Self, RecordingError> {
        let path = dir.join("episode.json");
        let text = std::fs::read_to_string(&path).map_err(|e| RecordingError::Read {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let recording: Recording =
            serde_json::from_str(&text).map_err(|e| RecordingError::Read {
                path: path.clone(),
                message: e.to_string(),
            })?;
        let invalid = |problem: String| RecordingError::Invalid {
            path: path.clone(),
            problem,
        };
        if recording.frames.is_empty() {
            return Err(invalid("no frames".into()));
        }
        if recording.width as usize > MAX_WIDTH
            || recording.height as usize > MAX_HEIGHT
            || recording.width == 0
            || recording.height == 0
        {
            return Err(invalid(format!(
                "{}x{} is outside 1x1..640x480",
                recording.width, recording.height
            )));
        }
        let mut rgb = Vec::new();
        let mut depth = Vec::new();
        for f in &recording.frames {
            let read = |name: &str| {
                image::open(dir.join(name)).map_err(|e| RecordingError::Read {
                    path: dir.join(name),
                    message: e.to_string(),
                })
            };
            let c = read(&f.rgb)?.to_rgb8();
            let d = match read(&f.depth)? {
                image::DynamicImage::ImageLuma16(d) => d,
                _ => {
                    return Err(RecordingError::Invalid {
                        path: dir.join(&f.depth),
                        problem: "depth must be a 16-bit grey PNG".into(),
                    })
                }
            };
            if c.dimensions() != (recording.width, recording.height)
                || d.dimensions() != (recording.width, recording.height)
            {
                return Err(RecordingError::Invalid {
                    path: dir.join(&f.rgb),
                    problem: "frame size differs from episode.json".into(),
                });
            }
            rgb.push(c.into_raw());
            depth.push(d.into_raw());
        }
        Ok(Self {
            recording,
            rgb,
            depth,
        })
    }

    /// Writes frame `index` into a loaned sample, stamped `capture_ns` with `sequence`.
    pub fn write(&self, index: usize, sequence: u64, capture_ns: u64, out: &mut RgbdFrame) {
        let r = &self.recording;
        let [fx, fy, cx, cy] = r.intrinsics;
        let h = &mut out.header;
        h.sequence = sequence;
        h.capture_ns = capture_ns;
        h.width = r.width;
        h.height = r.height;
        h.intrinsics = Intrinsics { fx, fy, cx, cy };
        h.depth_scale_m = r.depth_scale_m;
        h.trace.capture_ns = capture_ns;
        let n = (r.width * r.height) as usize;
        out.rgb[..3 * n].copy_from_slice(&self.rgb[index]);
        out.depth[..n].copy_from_slice(&self.depth[index]);
    }

    /// Time to wait before frame `index` (the recorded interval; 1/15 s for the first).
    pub fn interval_ns(&self, index: usize) -> u64 {
        let f = &self.recording.frames;
        if index == 0 || index >= f.len() {
            return 66_666_667;
        }
        f[index]
            .capture_ns
            .saturating_sub(f[index - 1].capture_ns)
            .clamp(1_000_000, 1_000_000_000)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::zeroed_in_place;

    #[test]
    fn a_recording_round_trips() -> Result<(), Box<dyn std::error::Error>> {
        let dir = std::env::temp_dir().join(format!("svm-rec-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut recorder = Recorder::new(&dir)?;
        let mut slot = Box::<RgbdFrame>::new_uninit();
        let frame = zeroed_in_place(&mut *slot);
        for seq in 1..=3u64 {
            frame.header.sequence = seq;
            frame.header.capture_ns = seq * 66_000_000;
            frame.header.width = 64;
            frame.header.height = 48;
            frame.header.depth_scale_m = 1e-4;
            frame.header.intrinsics = Intrinsics {
                fx: 40.0,
                fy: 40.0,
                cx: 32.0,
                cy: 24.0,
            };
            for i in 0..64 * 48 {
                frame.rgb[3 * i] = (i as u64 + seq) as u8;
                frame.depth[i] = (1000 + i as u64 + seq) as u16;
            }
            recorder.add_frame(frame)?;
            recorder.add_state(&RobotState {
                stamp_ns: seq,
                ..RobotState::default()
            });
        }
        assert_eq!(recorder.finish()?, 3);
        let replay = Replay::load(&dir)?;
        assert_eq!(replay.recording.robot_states.len(), 3);
        assert_eq!(replay.interval_ns(2), 66_000_000);
        let mut slot = Box::<RgbdFrame>::new_uninit();
        let out = zeroed_in_place(&mut *slot);
        replay.write(1, 77, 5, out);
        assert_eq!(
            (
                out.header.sequence,
                out.header.width,
                out.header.intrinsics.fx
            ),
            (77, 64, 40.0)
        );
        assert_eq!(out.rgb[3 * 10], 12);
        assert_eq!(out.depth[10], 1012);
        // A missing frame file is named in the error.
        std::fs::remove_file(dir.join("frames/000002_rgb.png"))?;
        let err = Replay::load(&dir)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("000002_rgb.png"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
        Ok(())
    }
}
