//! Parser fuzzing: arbitrary text must parse or fail with an error, never panic; a parsed
//! formula must print (Display) to text that parses back to the same tree.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tamp_engine::ltl::parse;

fuzz_target!(|data: &[u8]| {
    let Ok(src) = std::str::from_utf8(data) else {
        return;
    };
    match parse(src) {
        Ok(f) => {
            let printed = f.to_string();
            let again = parse(&printed).expect("printed formula parses");
            assert_eq!(again, f, "round trip of {src:?} via {printed:?}");
        }
        Err(e) => {
            // The message must render (line/column and caret) without panicking.
            let _ = e.to_string();
        }
    }
});
