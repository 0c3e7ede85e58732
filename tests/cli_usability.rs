//! The command line as a new user meets it: every option described, examples per subcommand,
//! negative numbers without `=`, a weights folder, an unknown `convert` output format, plurals.
//! Each wrong input exits 1 with a message naming the problem and leaves no output behind.

mod common;
use common::cli::{s, uoais};
use common::schema as schema_common;

use std::path::Path;
use std::process::Output;
use uoais_dev::fixture::test_fixture_dir;

const SUBCOMMANDS: [&str; 9] = ["infer", "parity", "convert", "bench", "eval", "eval-cases", "eval-coco", "synth", "train"];

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit code 1 (an error, not a usage error or a panic) and every needle in stderr.
fn assert_refused(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "exit code; stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}: {err}");
    }
}

/// Every option of every subcommand has a description in `-h`, and each subcommand shows
/// examples.
#[test]
fn every_option_is_described_and_every_subcommand_has_examples() {
    let mut undescribed = Vec::new();
    for cmd in SUBCOMMANDS {
        let out = uoais(&[cmd, "-h"]);
        assert!(out.status.success());
        let help = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(help.contains("Example:") || help.contains("Examples:"), "{cmd}: no examples");
        assert!(help.contains(&format!("uoais {cmd} ")), "{cmd}: examples do not show the command");
        let lines: Vec<&str> = help.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let t = line.trim_start();
            let is_option = t.starts_with("--") || t.starts_with("-h") || (t.starts_with('<') && line.starts_with("  "));
            if !is_option || t.starts_with("--help") {
                continue;
            }
            // `--name <VALUE>  description`, or the description on the next, deeper line.
            let spec_end = t.find("  ").unwrap_or(t.len());
            let rest = t[spec_end..].trim();
            let next_is_description = lines.get(i + 1).is_some_and(|n| {
                let nt = n.trim_start();
                n.len() - nt.len() > line.len() - t.len() && !nt.is_empty() && !nt.starts_with('-')
            });
            if (rest.is_empty() || rest.starts_with('[')) && !next_is_description {
                undescribed.push(format!("{cmd}: {}", t.trim()));
            }
        }
    }
    assert!(undescribed.is_empty(), "options without a description:\n{}", undescribed.join("\n"));

    let infer = String::from_utf8_lossy(&uoais(&["infer", "--help"]).stdout).into_owned();
    for needle in ["`rgbd`", "`depth`", "`tiny_rgbd`", "github.com/gist-ailab/uoais", "non-commercial", "--rgb FILE --depth FILE | --depth FILE | --dir DIR"] {
        assert!(infer.contains(needle), "infer --help lacks {needle:?}");
    }
    let synth = String::from_utf8_lossy(&uoais(&["synth", "--help"]).stdout).into_owned();
    for needle in ["Objects on a table top", "Evaluation data", "Image width", "Image height", "without cast shadows"] {
        assert!(synth.contains(needle), "synth --help lacks {needle:?}");
    }
}

/// `--score-thresh -1` (no `=`) reaches the command, which judges the value.
#[test]
fn negative_numbers_need_no_equals_sign() {
    let tmp = tempfile::tempdir().unwrap();
    let t = test_fixture_dir("tiny_rgbd");
    let out_dir = tmp.path().join("out");
    let (w, r, d) = (t.join("model_final.pth"), t.join("rgb.png"), t.join("depth.png"));
    let infer = |extra: &[&str]| {
        let mut args = vec!["infer", "--config", "tiny_rgbd", "--weights", s(&w)];
        args.extend_from_slice(&["--rgb", s(&r), "--depth", s(&d), "--out", s(&out_dir)]);
        args.extend_from_slice(extra);
        uoais(&args)
    };
    assert_refused(&infer(&["--score-thresh", "-1"]), &["score threshold must be within [0, 1], got -1"]);
    assert_refused(&infer(&["--nms-thresh", "-0.5"]), &["NMS threshold must be within [0, 1], got -0.5"]);
    // A value the parser judges: a usage error (exit 2) with the parser's reason, not "unexpected argument".
    let o = infer(&["--depth-scale", "-3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("depth scale must be 'auto', a unit (mm, cm, m, 0.1mm) or a positive number"), "{}", stderr(&o));
    assert!(!out_dir.exists());
    // eval: a negative threshold keeps everything; the error here is the missing dataset.
    let root = tmp.path().join("no_such_dataset");
    let o = uoais(&["eval", "--dataset", "osd", "--root", s(&root), "--predictions", s(tmp.path()), "--score-thresh", "-1"]);
    assert_refused(&o, &[s(&root)]);
    assert!(!stderr(&o).contains("unexpected argument"), "{}", stderr(&o));
    // convert --iteration -1 parses; the error is the missing input.
    let missing = tmp.path().join("missing.pth");
    let o = uoais(&["convert", s(&missing), s(&tmp.path().join("o.pth")), "--iteration", "-1"]);
    assert_refused(&o, &[s(&missing)]);
}

#[test]
fn weights_folder_and_unknown_convert_format_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let t = test_fixture_dir("tiny_rgbd");
    let out_dir = tmp.path().join("out");
    let o = uoais(&[
        "infer", "--config", "tiny_rgbd", "--weights", s(&t), "--rgb", s(&t.join("rgb.png")), "--depth", s(&t.join("depth.png")), "--out", s(&out_dir),
    ]);
    assert_refused(&o, &[s(&t), "is a directory", "did you mean", "model_final.pth"]);
    assert!(!stderr(&o).contains("does not exist"));
    assert!(!out_dir.exists(), "nothing written");

    let weights = t.join("model_final.pth");
    for name in ["x.bin", "x", "x.safetensor"] {
        let target = tmp.path().join(name);
        let o = uoais(&["convert", s(&weights), s(&target)]);
        assert_refused(&o, &[s(&target), "names no output format", ".safetensors", ".pth"]);
        assert!(!target.exists(), "{name}: nothing written");
    }
    let ok = tmp.path().join("x.SAFETENSORS");
    assert!(uoais(&["convert", s(&weights), s(&ok)]).status.success());
    assert!(ok.is_file());
}

/// One image gives "1 instance" / "1 of 1 image"; other counts the plural.
#[test]
fn counts_are_singular_or_plural() {
    let tmp = tempfile::tempdir().unwrap();
    let t = test_fixture_dir("tiny_rgbd");
    let dir = tmp.path().join("osd");
    std::fs::create_dir_all(dir.join("image_color")).unwrap();
    std::fs::create_dir_all(dir.join("disparity")).unwrap();
    std::fs::copy(t.join("rgb.png"), dir.join("image_color/a.png")).unwrap();
    std::fs::copy(t.join("depth.png"), dir.join("disparity/a.png")).unwrap();
    let out_dir = tmp.path().join("out");
    let o = uoais(&["infer", "--config", "tiny_rgbd", "--weights", s(&t.join("model_final.pth")), "--dir", s(&dir), "--out", s(&out_dir), "--no-vis", "--threads", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("1 of 1 image written"), "{stdout}");
    schema_common::assert_valid_predictions(&out_dir.join("a.json"));
    let n = uoais::output::predictions::ImagePredictions::read(&out_dir.join("a.json")).unwrap().instances.len();
    let want = if n == 1 { "a.png: 1 instance (".to_string() } else { format!("a.png: {n} instances (") };
    assert!(stdout.contains(&want), "{stdout} lacks {want:?}");
}

/// Issue 15: an error says each thing once — the path, the OS error — and quotes a non-YAML
/// config file by its start only.
#[test]
fn errors_say_each_thing_once() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let once = |o: &Output, needle: &str| {
        let e = stderr(o);
        assert!(!o.status.success());
        assert_eq!(e.matches(needle).count(), 1, "{needle:?} should appear once in: {e}");
    };
    let missing = d.join("missing.pth");
    once(&uoais(&["convert", s(&missing), s(&d.join("x.safetensors"))]), "os error 2");
    let junk = d.join("junk.pth");
    std::fs::write(&junk, "root:x:0:0:root:/root:/bin/bash\n".repeat(40)).unwrap();
    let depth = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/osd_sample/disparity/test42.png");
    once(&uoais(&["infer", "--weights", s(&junk), "--depth", s(&depth), "--out", s(&d.join("o"))]), s(&junk));
    // Swapped arguments: an image given as the weights is named as one.
    once(&uoais(&["convert", s(&depth), s(&d.join("x.safetensors"))]), "a PNG image");
    let o = uoais(&["infer", "--config", s(&junk), "--weights", s(&junk), "--depth", s(&depth), "--out", s(&d.join("o"))]);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("characters)") && e.len() < 600, "a long string is quoted by its start: {e}");
    let osd = d.join("osd");
    assert!(uoais(&["synth", "--out", s(&osd), "--layout", "osd", "--num", "1", "--width", "64", "--height", "48"]).status.success());
    let o = uoais(&["eval", "--dataset", "osd", "--root", s(&osd), "--predictions", s(&d.join("nope"))]);
    once(&o, "does not exist");
    assert!(!d.join("o").exists());
}
