//! A zenoh session as the link needs it: TCP endpoints, no multicast scouting and gossip that
//! never connects to what it learns (a link talks only to the endpoints it is given), and
//! zenoh's user/password check.

use std::path::{Path, PathBuf};

use zenoh::Wait;

use crate::LinkError;

/// What a session listens on, connects to, and how it authenticates.
#[derive(Clone, Debug, Default)]
pub struct Endpoints {
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// The robot's side: the file of `user:password` lines of the stations allowed in.
    pub users: Option<PathBuf>,
    /// A station's side: the file holding its own `user:password` line.
    pub credentials: Option<PathBuf>,
}

/// A secret file: it must exist and be readable by its owner only (as ssh demands of a key),
/// since anyone who reads it can drive the robot.
pub fn read_secret(path: &Path, what: &str) -> Result<String, LinkError> {
    let err = |problem: String| LinkError::Secret {
        file: path.display().to_string(),
        problem,
    };
    let meta = std::fs::metadata(path).map_err(|e| err(format!("cannot read the {what}: {e}")))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(err(format!(
                "the {what} is readable by others (mode {mode:03o}); expected 600 (`chmod 600 {}`)",
                path.display()
            )));
        }
    }
    let _ = meta;
    std::fs::read_to_string(path).map_err(|e| err(format!("cannot read the {what}: {e}")))
}

/// `user:password` from a station's credentials file (its first non-empty line).
pub fn credentials(path: &Path) -> Result<(String, String), LinkError> {
    let text = read_secret(path, "station's credentials")?;
    let line = text.lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or("");
    match line.split_once(':') {
        Some((user, password)) if !user.is_empty() && !password.is_empty() => {
            Ok((user.to_string(), password.to_string()))
        }
        _ => Err(LinkError::Secret {
            file: path.display().to_string(),
            problem: "expected a `user:password` line".into(),
        }),
    }
}

/// The users file checked: at least one `user:password` line, none malformed.
fn check_users(path: &Path) -> Result<(), LinkError> {
    let text = read_secret(path, "file of allowed stations")?;
    let mut n = 0;
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        match line.split_once(':') {
            Some((u, p)) if !u.is_empty() && !p.is_empty() => n += 1,
            _ => {
                return Err(LinkError::Secret {
                    file: format!("{}:{}", path.display(), i + 1),
                    problem: "expected a `user:password` line".into(),
                });
            }
        }
    }
    if n == 0 {
        return Err(LinkError::Secret {
            file: path.display().to_string(),
            problem: "allows no station; expected `user:password` lines".into(),
        });
    }
    Ok(())
}

/// The zenoh configuration of `e`.
pub fn config(e: &Endpoints) -> Result<zenoh::Config, LinkError> {
    let mut auth = serde_json_like::Object::default();
    if let Some(users) = &e.users {
        check_users(users)?;
        auth.push("dictionary_file", &users.display().to_string());
    }
    if let Some(file) = &e.credentials {
        let (user, password) = credentials(file)?;
        auth.push("user", &user);
        auth.push("password", &password);
    }
    let list = |v: &[String]| {
        v.iter()
            .map(|s| serde_json_like::quote(s))
            .collect::<Vec<_>>()
            .join(",")
    };
    let text = format!(
        "{{mode:\"peer\",listen:{{endpoints:[{}]}},connect:{{endpoints:[{}],timeout_ms:3000,exit_on_failure:true}},scouting:{{multicast:{{enabled:false}},gossip:{{enabled:true,autoconnect:{{router:[],peer:[],client:[]}}}}}},transport:{{auth:{{usrpwd:{}}}}}}}",
        list(&e.listen),
        list(&e.connect),
        auth.text()
    );
    zenoh::Config::from_json5(&text).map_err(|err| LinkError::Zenoh {
        doing: "configure the session".into(),
        message: err.to_string(),
    })
}

/// Opens the session; a refused connection (a wrong password looks the same: the robot closes
/// it) is an error naming the endpoints.
pub fn open(e: &Endpoints) -> Result<zenoh::Session, LinkError> {
    let config = config(e)?;
    zenoh::open(config).wait().map_err(|err| LinkError::Zenoh {
        doing: if e.connect.is_empty() {
            format!("listen on {}", e.listen.join(", "))
        } else {
            format!(
                "reach {} (the robot may be down, or refused this station's credentials)",
                e.connect.join(", ")
            )
        },
        message: first_line(&err.to_string()),
    })
}

/// zenoh's message without the source location it appends.
fn first_line(s: &str) -> String {
    let s = s.lines().next().unwrap_or("");
    match s.find(" at /") {
        Some(i) => s[..i].to_string(),
        None => s.to_string(),
    }
}

/// Just enough JSON5 writing for the configuration (no serde_json dependency for three keys).
mod serde_json_like {
    /// A JSON string literal.
    pub fn quote(s: &str) -> String {
        let mut out = String::with_capacity(s.len() + 2);
        out.push('"');
        for c in s.chars() {
            match c {
                '"' => out.push_str("\\\""),
                '\\' => out.push_str("\\\\"),
                c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
                c => out.push(c),
            }
        }
        out.push('"');
        out
    }

    /// An object of string values.
    #[derive(Default)]
    pub struct Object(Vec<(String, String)>);

    impl Object {
        pub fn push(&mut self, key: &str, value: &str) {
            self.0.push((key.to_string(), quote(value)));
        }
        pub fn text(&self) -> String {
            let body: Vec<String> = self.0.iter().map(|(k, v)| format!("{k}:{v}")).collect();
            format!("{{{}}}", body.join(","))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn secret(dir: &Path, name: &str, text: &str, mode: u32) -> PathBuf {
        use std::os::unix::fs::PermissionsExt;
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
        p
    }

    #[test]
    fn secrets_readable_by_others_or_malformed_are_refused() {
        let dir = std::env::temp_dir().join(format!("ferroclimb-link-secrets-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let open = secret(&dir, "open", "station:pw\n", 0o644);
        let e = credentials(&open).unwrap_err().to_string();
        assert!(e.contains("readable by others") && e.contains("chmod 600"), "{e}");
        let bad = secret(&dir, "bad", "station\n", 0o600);
        assert!(credentials(&bad).unwrap_err().to_string().contains("user:password"));
        let good = secret(&dir, "good", "\nstation:pw\n", 0o600);
        assert_eq!(credentials(&good).unwrap(), ("station".into(), "pw".into()));
        let users = secret(&dir, "users", "a:1\nb\n", 0o600);
        let e = check_users(&users).unwrap_err().to_string();
        assert!(e.contains("users:2"), "{e}");
        let none = secret(&dir, "none", "\n", 0o600);
        assert!(
            check_users(&none)
                .unwrap_err()
                .to_string()
                .contains("allows no station")
        );
        let missing = dir.join("missing");
        assert!(credentials(&missing).unwrap_err().to_string().contains("missing"));
        // A password with quotes and backslashes survives into the configuration.
        let odd = secret(&dir, "odd", "st:p\"w\\x\n", 0o600);
        let c = config(&Endpoints {
            connect: vec!["tcp/127.0.0.1:1".into()],
            credentials: Some(odd),
            ..Endpoints::default()
        });
        assert!(c.is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
