//! Everything that can be wrong with a capture, each naming the file, the line or record,
//! and the field. Validation collects all of them before failing.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;

/// Where in an input file a problem is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Location {
    pub file: PathBuf,
    #[serde(flatten)]
    pub position: Position,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Position {
    /// The whole file.
    File,
    /// 1-based line of a text file.
    Line(usize),
    /// 0-based record index in a binary file.
    Record(usize),
    /// A JSON path such as `frames[3].transform_matrix`.
    Json(String),
}

impl Location {
    pub fn file(file: impl AsRef<Path>) -> Self {
        Self {
            file: file.as_ref().to_path_buf(),
            position: Position::File,
        }
    }

    pub fn line(file: impl AsRef<Path>, line: usize) -> Self {
        Self {
            file: file.as_ref().to_path_buf(),
            position: Position::Line(line),
        }
    }

    pub fn record(file: impl AsRef<Path>, index: usize) -> Self {
        Self {
            file: file.as_ref().to_path_buf(),
            position: Position::Record(index),
        }
    }

    pub fn json(file: impl AsRef<Path>, path: impl Into<String>) -> Self {
        Self {
            file: file.as_ref().to_path_buf(),
            position: Position::Json(path.into()),
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let file = self.file.display();
        match &self.position {
            Position::File => write!(f, "{file}"),
            Position::Line(n) => write!(f, "{file}:{n}"),
            Position::Record(n) => write!(f, "{file} (record {n})"),
            Position::Json(p) => write!(f, "{file} ({p})"),
        }
    }
}

/// The kind of identifier a duplicate-id problem is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IdKind {
    Camera,
    Image,
    Point3D,
    ImageName,
}

impl fmt::Display for IdKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            IdKind::Camera => "CAMERA_ID",
            IdKind::Image => "IMAGE_ID",
            IdKind::Point3D => "POINT3D_ID",
            IdKind::ImageName => "NAME",
        })
    }
}

/// One problem found in a capture.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CaptureProblem {
    #[error("{at}: empty capture: {reason}")]
    EmptyCapture { at: Location, reason: String },

    #[error("{at}: field {field}: {message}")]
    Parse {
        at: Location,
        field: String,
        message: String,
    },

    #[error("{at}: duplicate {kind} {id} (first at {first})")]
    DuplicateId {
        at: Location,
        kind: IdKind,
        id: String,
        first: Location,
    },

    #[error("{at}: image {image_id} field NAME: image file {} does not exist", path.display())]
    MissingImageFile {
        at: Location,
        image_id: u32,
        path: PathBuf,
    },

    #[error("{}: unreadable image: {reason}", path.display())]
    UnreadableImage { path: PathBuf, reason: String },

    #[error(
        "{}: image is {}x{} ({:.0} megapixels), over the limit of {} megapixels",
        path.display(), size.0, size.1, size.0 as f64 * size.1 as f64 / 1e6, crate::scene::validate::MAX_IMAGE_MEGAPIXELS
    )]
    ImageTooLarge { path: PathBuf, size: (u32, u32) },

    #[error(
        "{}: image is {}x{} but camera {camera_id} ({camera_at}) fields WIDTH, HEIGHT say {}x{}",
        path.display(), image_size.0, image_size.1, camera_size.0, camera_size.1
    )]
    ImageSizeMismatch {
        path: PathBuf,
        image_size: (u32, u32),
        camera_id: u32,
        camera_size: (u32, u32),
        camera_at: Location,
    },

    #[error(
        "{}: mask is {}x{} but its image is {}x{}",
        path.display(), mask_size.0, mask_size.1, image_size.0, image_size.1
    )]
    MaskSizeMismatch {
        path: PathBuf,
        mask_size: (u32, u32),
        image_size: (u32, u32),
    },

    #[error("{at}: image {image_id} field {field}: {message}")]
    BadPose {
        at: Location,
        image_id: u32,
        field: &'static str,
        message: String,
    },

    #[error("{at}: image {image_id} field CAMERA_ID: camera {camera_id} is not in the model")]
    UnknownCamera {
        at: Location,
        image_id: u32,
        camera_id: u32,
    },

    #[error("{at}: camera {camera_id} field {field}: {message}")]
    BadIntrinsics {
        at: Location,
        camera_id: u32,
        field: &'static str,
        message: String,
    },

    #[error(
        "{at}: point {point_id} field TRACK: image {image_id} is not in the model{}",
        if *more_points > 0 { format!(" ({more_points} more points name it)") } else { String::new() }
    )]
    TrackUnknownImage {
        at: Location,
        point_id: u64,
        image_id: u32,
        /// Further points whose tracks name the same unknown image (reported once).
        more_points: usize,
    },

    #[error("{at}: a capture needs at least 2 images, found {count}")]
    TooFewImages { at: Location, count: usize },

    /// A NAME that would resolve outside the image directory (absolute, `..`, …): refused
    /// before any file is opened, so the capture can neither read nor overwrite other files.
    #[error("{at}: image {image_id} field NAME: {name:?} is not a safe relative path: {reason}")]
    UnsafeImageName {
        at: Location,
        image_id: u32,
        name: String,
        reason: String,
    },
}

impl CaptureProblem {
    /// Stable machine-readable code, used in JSON reports and API errors.
    pub fn code(&self) -> &'static str {
        match self {
            Self::EmptyCapture { .. } => "empty_capture",
            Self::Parse { .. } => "parse_error",
            Self::DuplicateId { .. } => "duplicate_id",
            Self::MissingImageFile { .. } => "missing_image_file",
            Self::UnreadableImage { .. } => "unreadable_image",
            Self::ImageTooLarge { .. } => "image_too_large",
            Self::ImageSizeMismatch { .. } => "image_size_mismatch",
            Self::MaskSizeMismatch { .. } => "mask_size_mismatch",
            Self::BadPose { .. } => "bad_pose",
            Self::UnknownCamera { .. } => "unknown_camera",
            Self::BadIntrinsics { .. } => "bad_intrinsics",
            Self::TrackUnknownImage { .. } => "track_unknown_image",
            Self::TooFewImages { .. } => "too_few_images",
            Self::UnsafeImageName { .. } => "unsafe_image_name",
        }
    }

    /// The file the problem is in.
    pub fn file(&self) -> &Path {
        match self {
            Self::EmptyCapture { at, .. }
            | Self::Parse { at, .. }
            | Self::DuplicateId { at, .. }
            | Self::MissingImageFile { at, .. }
            | Self::BadPose { at, .. }
            | Self::UnknownCamera { at, .. }
            | Self::BadIntrinsics { at, .. }
            | Self::TrackUnknownImage { at, .. }
            | Self::TooFewImages { at, .. }
            | Self::UnsafeImageName { at, .. } => &at.file,
            Self::UnreadableImage { path, .. }
            | Self::ImageTooLarge { path, .. }
            | Self::ImageSizeMismatch { path, .. }
            | Self::MaskSizeMismatch { path, .. } => path,
        }
    }

    pub fn report(&self) -> ProblemReport {
        ProblemReport {
            code: self.code(),
            file: self.file().to_path_buf(),
            message: self.to_string(),
        }
    }
}

/// Serializable form of a problem for `--json` output and the HTTP API.
#[derive(Debug, Clone, Serialize)]
pub struct ProblemReport {
    pub code: &'static str,
    pub file: PathBuf,
    pub message: String,
}

/// All problems found in a capture; validation fails with this when the list is non-empty.
#[derive(Debug, Clone, thiserror::Error)]
pub struct CaptureErrors {
    pub problems: Vec<CaptureProblem>,
}

impl CaptureErrors {
    pub fn reports(&self) -> Vec<ProblemReport> {
        self.problems.iter().map(CaptureProblem::report).collect()
    }
}

impl fmt::Display for CaptureErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.problems.len();
        write!(
            f,
            "invalid capture: {n} problem{}",
            if n == 1 { "" } else { "s" }
        )?;
        for p in &self.problems {
            write!(f, "\n  - {p}")?;
        }
        Ok(())
    }
}
