// Shared by the targets: the parsers read files, so each input is written to a per-process file
// in /dev/shm (memory, no disk traffic) under the extension the parser sniffs or expects.

use std::path::PathBuf;

pub fn as_file(data: &[u8], ext: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uoais-fuzz-{}", std::process::id()));
    let dir = if std::path::Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm").join(dir.file_name().unwrap()) } else { dir };
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("input.{ext}"));
    std::fs::write(&path, data).unwrap();
    path
}
