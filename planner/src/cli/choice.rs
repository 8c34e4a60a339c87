//! clap parsing for the library's `Named` enums: their names and aliases, listed in `--help`
//! with each value's help, without the library depending on clap.

use std::ffi::OsStr;
use std::marker::PhantomData;

use clap::builder::{PossibleValue, TypedValueParser};
use clap::error::{ContextKind, ContextValue, ErrorKind};
use tamp::choice::Named;

/// `#[arg(value_parser = choice::<T>())]`.
#[derive(Clone, Copy)]
pub struct ChoiceParser<T>(PhantomData<T>);

pub fn choice<T: Named>() -> ChoiceParser<T> {
    ChoiceParser(PhantomData)
}

impl<T: Named + Clone> TypedValueParser for ChoiceParser<T> {
    type Value = T;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &OsStr,
    ) -> Result<T, clap::Error> {
        let s = value.to_string_lossy();
        T::from_name(&s).ok_or_else(|| {
            let mut e = clap::Error::new(ErrorKind::InvalidValue).with_cmd(cmd);
            if let Some(arg) = arg {
                e.insert(ContextKind::InvalidArg, ContextValue::String(arg.to_string()));
            }
            e.insert(ContextKind::InvalidValue, ContextValue::String(s.into_owned()));
            e.insert(
                ContextKind::ValidValue,
                ContextValue::Strings(T::CHOICES.iter().map(|c| c.name.to_string()).collect()),
            );
            e
        })
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        Some(Box::new(T::CHOICES.iter().map(|c| {
            PossibleValue::new(c.name)
                .aliases(c.aliases.iter().copied())
                .help(c.help)
        })))
    }
}
